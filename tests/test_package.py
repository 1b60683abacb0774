"""The package's public names, its lazy exports and the start-up cost of ``hfo``."""

from __future__ import annotations

import importlib
import inspect
import json
import re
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


def test_every_exported_name_is_the_object_its_module_defines():
    assert len(hfo_analysis.__all__) == len(set(hfo_analysis.__all__))
    for name in hfo_analysis.__all__:
        module = importlib.import_module(f"hfo_analysis.{hfo_analysis._MODULE_OF[name]}")
        value = getattr(hfo_analysis, name)
        assert value is getattr(module, name), name
        assert name in module.__all__, f"{name} is public in hfo_analysis but not in {module.__name__}.__all__"
        defined_in = getattr(value, "__module__", module.__name__)
        assert defined_in.startswith("hfo_analysis"), f"{name} is re-exported from {defined_in}"
    assert set(dir(hfo_analysis)) >= set(hfo_analysis.__all__)


def test_internals_stay_out_of_the_top_level_but_importable():
    from hfo_analysis.certify import LyapunovSDP
    from hfo_analysis.flow import LinearFlow
    from hfo_analysis.sweep import apply_point

    for internal in (LinearFlow, LyapunovSDP, apply_point):
        assert internal.__name__ not in hfo_analysis.__all__


def _package_types(annotation: str, namespace: dict) -> set[str]:
    """The names in a return annotation that are classes defined in hfo_analysis."""
    names = set(re.findall(r"[A-Za-z_]\w*", annotation))
    return {
        name
        for name in names
        if isinstance(namespace.get(name), type) and namespace[name].__module__.startswith("hfo_analysis")
    }


def test_the_result_types_of_exported_functions_are_exported():
    """Whoever can call an exported function can name (and isinstance-check) what it returns."""
    missing = {}
    for name in hfo_analysis.__all__:
        value = getattr(hfo_analysis, name)
        if not inspect.isfunction(value):
            continue
        annotation = inspect.signature(value).return_annotation
        if annotation is inspect.Signature.empty:
            continue
        namespace = sys.modules[value.__module__].__dict__
        absent = _package_types(str(annotation), namespace) - set(hfo_analysis.__all__)
        if absent:
            missing[name] = sorted(absent)
    assert not missing, missing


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
