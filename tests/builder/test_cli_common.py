import logging

import pytest

from builder import cli, cli_common


def test_version_falls_back_to_the_source_tree(monkeypatch):
    import importlib.metadata as md

    import builder

    def missing(name):
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(md, "version", missing)
    assert cli_common.package_version() == builder.__version__


def test_builder_version_help_and_subcommand_version_option(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("python -m builder (assembly2d) ")
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    assert "examples:\n  python -m builder build --version 1 " in out
    # build's own --version (the dataset version) is untouched by the top-level one
    args = cli.parser().parse_args(["-q", "build", "--version", "1", "--quiet"])
    assert args.version == "1" and args.quiet and args.log_quiet == 1


@pytest.mark.parametrize(
    ("flags", "level"),
    [([], logging.INFO), (["-q"], logging.WARNING), (["-qq"], logging.ERROR),
     (["-v"], logging.DEBUG), (["-vv"], logging.DEBUG), (["-v", "-q"], logging.INFO)],
)
def test_verbosity_levels(flags, level, capsys):
    args = cli.parser().parse_args([*flags, "verify", "x"])
    assert cli_common.setup_logging_from(args) == level
    for name in cli_common.PACKAGES:
        logger = logging.getLogger(name)
        assert logger.level == level and len(logger.handlers) == 1  # replaced, not stacked
    logging.getLogger("benchmark.results").info("an info line")
    logging.getLogger("builder.pipeline").warning("a warning line")
    err = capsys.readouterr().err
    assert ("an info line" in err) == (level <= logging.INFO)
    assert ("a warning line" in err) == (level <= logging.WARNING)
