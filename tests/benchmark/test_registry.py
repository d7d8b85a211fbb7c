import pytest

from benchmark.interfaces import Baseline
from benchmark.registry import BASELINES, TASKS, Registry, RegistryError
from builder.errors import Assembly2DError, UnknownNameError


def _fresh() -> Registry:
    return Registry("baseline", lambda o: isinstance(o, type) and issubclass(o, Baseline),
                    "a Baseline subclass")


class _Dummy(Baseline):
    def predict(self, pairs):
        return []


def test_builtin_names():
    assert TASKS.names() == [
        "assembly", "assembly-thesis", "conformity", "conformity-decisions", "conformity-ivar",
        "conformity-progress", "conformity-ranking", "conformity-reader", "conformity-thesis"
    ]
    assert {"random-policy", "greedy-oracle3d", "greedy-learned2d", "ppo-oracle3d",
            "ppo-learned2d"} <= set(BASELINES.names())
    assert BASELINES.get("random-policy").task_kind == "assembly"
    assert BASELINES.get("silhouette").task_kind == "conformity"
    assert {"random", "constant", "bias-probe", "silhouette"} <= set(BASELINES.names())
    assert BASELINES.get("random").name == "random"


def test_duplicate_registration_is_refused():
    reg = _fresh()
    reg.register("dummy", _Dummy)
    with pytest.raises(RegistryError, match="already registered"):
        reg.register("dummy", _Dummy)
    with pytest.raises(RegistryError, match="already registered"):
        BASELINES.register("random", _Dummy)


def test_unknown_name_suggests():
    with pytest.raises(UnknownNameError, match="did you mean 'random'") as info:
        BASELINES.get("randm")
    assert isinstance(info.value, Assembly2DError) and isinstance(info.value, KeyError)
    with pytest.raises(UnknownNameError, match="did you mean 'conformity'"):
        TASKS.get("conformty")
    with pytest.raises(UnknownNameError, match="silhouette"):
        BASELINES.resolve("random,silhouete")


@pytest.mark.parametrize("name", ["a__b", "Upper", "", "x y", "-lead"])
def test_bad_names_are_refused(name):
    with pytest.raises(RegistryError, match="bad baseline name"):
        _fresh().register(name, _Dummy)


def test_type_is_checked():
    with pytest.raises(RegistryError, match="must be a Baseline subclass"):
        _fresh().register("thing", object)
    with pytest.raises(RegistryError, match="must be"):
        TASKS.register("not-a-task", _Dummy)


def test_decorator_and_resolve():
    reg = _fresh()

    @reg.register("b-one")
    class One(_Dummy):
        pass

    reg.register("a-two", _Dummy)
    assert reg.get("b-one") is One
    assert reg.names() == ["a-two", "b-one"]
    assert reg.resolve(None) == ["a-two", "b-one"]
    assert reg.resolve("b-one, a-two,b-one") == ["b-one", "a-two"]
    assert "a-two" in reg and len(reg) == 2


def test_option_checks_name_the_baseline_option_and_value():
    class _Opts(_Dummy):
        name = "opts"
        options = {"steps": "", "pool": ""}

    ok = _Opts(options={"steps": "3", "pool": "all"})
    ok.check_int_options("steps")
    ok.check_choice_option("pool", ("budget", "all"))
    _Opts().check_int_options("steps")  # an option not given is not checked
    for bad in ("0", "-1", "2.5", "x"):
        msg = rf"opts: steps='{bad}': expected an integer >= 1"
        with pytest.raises(Assembly2DError, match=msg):
            _Opts(options={"steps": bad}).check_int_options("steps")
    with pytest.raises(Assembly2DError, match="opts: pool='some': expected 'budget' or 'all'"):
        _Opts(options={"pool": "some"}).check_choice_option("pool", ("budget", "all"))


def test_float_option_and_epochs_come_from_options_or_the_budget():
    from benchmark.budget import get_budget

    class _Opts(_Dummy):
        name = "opts"
        options = {"rate": "", "epochs": ""}

    assert _Opts(options={"rate": "0.25"}).check_float_option("rate") == 0.25
    assert _Opts().check_float_option("rate") is None
    for bad in ("-0.5", "nan", "inf", "x", ""):
        with pytest.raises(Assembly2DError, match=rf"opts: rate='{bad}': expected a number >= 0"):
            _Opts(options={"rate": bad}).check_float_option("rate")
    assert _Opts(options={"rate": "0"}).check_float_option("rate") == 0.0
    with pytest.raises(Assembly2DError, match=r"opts: rate='0': expected a number > 0"):
        _Opts(options={"rate": "0"}).check_float_option("rate", strict=True)
    assert _Opts(options={"rate": "0.99"}).check_float_option("rate", below=1.0) == 0.99
    with pytest.raises(Assembly2DError, match=r"opts: rate='1': expected a number >= 0 and < 1"):
        _Opts(options={"rate": "1"}).check_float_option("rate", below=1.0)
    assert _Opts(options={"rate": "1"}).check_float_option("rate", at_most=1.0) == 1.0
    for bad in ("1.5", "inf"):
        with pytest.raises(Assembly2DError,
                           match=rf"opts: rate='{bad}': expected a number >= 0 and <= 1"):
            _Opts(options={"rate": bad}).check_float_option("rate", at_most=1.0)
    cpu = get_budget("cpu")
    assert _Opts(budget=cpu).epochs == cpu.epochs
    assert _Opts(budget=cpu, options={"epochs": "7"}).epochs == 7 != cpu.epochs
