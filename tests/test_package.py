"""The package's public names, its lazy exports and the start-up cost of ``hfo``."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import hfo_analysis
from hfo_analysis.cli import COMMANDS, build_parser

#: Modules that ``import hfo_analysis`` and ``hfo --help`` must not import.
HEAVY = ("matplotlib", "cvxpy", "casadi", "control", "dask", "distributed", "hfo_analysis.report")


def _imported_after(code: str, modules: tuple[str, ...] = HEAVY) -> list[str]:
    """The ``modules`` present in sys.modules after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {modules!r} if m in sys.modules]))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=False)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_every_exported_name_resolves_once():
    assert len(hfo_analysis.__all__) == len(set(hfo_analysis.__all__))
    for name in hfo_analysis.__all__:
        assert getattr(hfo_analysis, name) is not None, name
    assert set(dir(hfo_analysis)) >= set(hfo_analysis.__all__)


def test_importing_the_package_imports_no_heavy_module():
    assert _imported_after("import hfo_analysis") == []


def test_hfo_help_imports_no_heavy_module():
    code = "import sys\nfrom hfo_analysis.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    assert _imported_after(code) == []


def test_a_name_imports_its_module_only_on_first_use():
    modules = ("hfo_analysis.sets", "hfo_analysis.simulate")
    assert _imported_after("import hfo_analysis", modules) == []
    assert _imported_after("import hfo_analysis\nhfo_analysis.Box", modules) == ["hfo_analysis.sets"]


def test_simulate_is_the_function_even_after_its_module_is_imported():
    module = importlib.import_module("hfo_analysis.simulate")
    assert callable(hfo_analysis.simulate) and hfo_analysis.simulate is module.simulate
    from hfo_analysis import simulate

    assert simulate is module.simulate


def test_unknown_name_raises_attribute_error():
    try:
        hfo_analysis.no_such_name  # noqa: B018
    except AttributeError as error:
        assert "no_such_name" in str(error)
    else:
        raise AssertionError("expected AttributeError")


def test_command_summaries_are_the_ones_the_modules_register():
    registered = build_parser()._subparsers._group_actions[0]  # every sub-command registered
    helps = {action.dest: action.help for action in registered._choices_actions}
    assert helps == {name: summary for name, (_, summary) in COMMANDS.items()}
    lazy = build_parser(["constants"])._subparsers._group_actions[0]
    assert set(lazy.choices) == set(COMMANDS)
