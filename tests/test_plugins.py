"""Plugin discovery: built-ins through entry points, a real third-party install, broken plugins."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from retargetkit import registry
from retargetkit.plugins import plugin_infos

from conftest import run_cli
from venvs import chained_venv, plugin_pyproject, write_distribution

SIMPLE_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 1 0
  }
}
MOTION
Frames: 1
Frame Time: 0.5
1 2 3 0 0 0
"""


# -- (a) the built-ins -----------------------------------------------------------------
def test_builtin_entry_points_discovered(fresh_plugins):
    infos = {i.name: i for i in plugin_infos()}
    for name, module in (("bvh", "retargetkit_bvh"), ("humans", "retargetkit_humans")):
        assert name in infos, sorted(infos)
        assert infos[name].distribution == "retargetkit"
        assert infos[name].module == module
        assert infos[name].loaded and infos[name].error is None
    assert "retargetkit_register_sources" in infos["bvh"].hooks
    assert "retargetkit_register_human_profiles" in infos["humans"].hooks
    src = registry.lookup("source", "bvh")
    assert src.plugin == "bvh" and src.distribution == "retargetkit" and callable(src.target)
    for name in ("mocopi", "bandai"):
        reg = registry.lookup("human_profile", name)
        assert reg.plugin == "humans" and reg.distribution == "retargetkit"


def test_unknown_name_lists_installed(fresh_plugins):
    from retargetkit.errors import UnknownNameError

    with pytest.raises(UnknownNameError) as info:
        registry.lookup("source", "no-such-source")
    assert "bvh" in str(info.value) and "no-such-source" in str(info.value)


def test_cli_plugins_json_lists_builtins():
    proc = run_cli("plugins", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    sources = {e["name"]: e for e in out["registered"]["source"]}
    assert sources["bvh"]["distribution"] == "retargetkit"
    profiles = {e["name"]: e for e in out["registered"]["human_profile"]}
    assert {"mocopi", "bandai"} <= set(profiles) and profiles["mocopi"]["plugin"] == "humans"
    assert not [f for f in out["failed"] if f["plugin"] in ("bvh", "humans")]


def _register_sources(*names, plugin="zz_late"):
    from retargetkit.hookspecs import hookimpl
    from retargetkit.plugins import get_plugin_manager

    class Plugin:
        @staticmethod
        @hookimpl
        def retargetkit_register_sources(register):
            for n in names:
                register(n, object, description=f"from {plugin}")

    get_plugin_manager().register(Plugin(), name=plugin)


def test_a_builtin_name_cannot_be_taken(fresh_plugins, caplog):
    from retargetkit.hookspecs import hookimpl
    from retargetkit.plugins import get_plugin_manager

    class Broken:
        @staticmethod
        @hookimpl
        def retargetkit_register_sources(register):
            raise RuntimeError("boom")

    _register_sources("bvh", "late-only", plugin="aaa")  # sorts before the built-in
    get_plugin_manager().register(Broken(), name="zz_broken")
    sources = registry.all_registered("source")
    assert sources["bvh"].plugin == "bvh" and sources["bvh"].distribution == "retargetkit"
    assert sources["late-only"].plugin == "aaa"
    problems = registry.problems()
    refused = [p for p in problems if "refused" in p]
    assert len(refused) == 1 and "plugin 'aaa'" in refused[0] and "'bvh' (retargetkit)" in refused[0]
    assert "RETARGETKIT_OVERRIDE=source:bvh=aaa" in refused[0]
    assert any("zz_broken" in p and "RuntimeError: boom" in p for p in problems)
    # using the name says so once, as one line, and gets the built-in
    with caplog.at_level("ERROR", logger="retargetkit.plugins"):
        assert registry.lookup("source", "bvh").plugin == "bvh"
        registry.lookup("source", "bvh")
    lines = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0]


def test_a_name_two_plugins_register_is_an_error_naming_both(fresh_plugins):
    from retargetkit.errors import PluginConflictError

    _register_sources("twin", plugin="zz_one")
    _register_sources("twin", plugin="zz_two")
    assert "twin" not in registry.all_registered("source")
    with pytest.raises(PluginConflictError) as e:
        registry.lookup("source", "twin")
    assert "'zz_one'" in str(e.value) and "'zz_two'" in str(e.value) and "\n" not in str(e.value)


def test_an_explicit_override_picks_the_plugin(fresh_plugins, monkeypatch):
    from retargetkit.errors import ConfigError

    monkeypatch.setenv("RETARGETKIT_OVERRIDE", "source:bvh=aaa, source:twin=zz_two")
    _register_sources("bvh", plugin="aaa")
    _register_sources("twin", plugin="zz_one")
    _register_sources("twin", plugin="zz_two")
    assert registry.lookup("source", "bvh").plugin == "aaa"
    assert registry.lookup("source", "twin").plugin == "zz_two"
    assert any("overridden by plugin 'aaa'" in p for p in registry.problems())
    registry.reset()
    monkeypatch.setenv("RETARGETKIT_OVERRIDE", "bvh=aaa")
    with pytest.raises(ConfigError, match="RETARGETKIT_OVERRIDE: 'bvh=aaa': expected kind:name=plugin"):
        registry.lookup("source", "bvh")


# -- (d) RETARGETKIT_LOAD_PLUGINS ---------------------------------------------------------
def test_load_plugins_empty_loads_none(fresh_plugins):
    fresh_plugins.setenv("RETARGETKIT_LOAD_PLUGINS", "")
    infos = plugin_infos()
    assert infos and not any(i.loaded for i in infos)
    assert all("RETARGETKIT_LOAD_PLUGINS" in i.error for i in infos)
    for kind in registry.KINDS:
        assert registry.all_registered(kind) == {}


def test_load_plugins_selects_by_entry_point_or_distribution(fresh_plugins):
    fresh_plugins.setenv("RETARGETKIT_LOAD_PLUGINS", "humans")
    loaded = {i.name for i in plugin_infos() if i.loaded}
    assert loaded == {"humans"}
    assert set(registry.all_registered("human_profile")) >= {"mocopi", "bandai"}
    assert registry.all_registered("source") == {}
    from retargetkit.registry import reset_plugins

    reset_plugins()
    fresh_plugins.setenv("RETARGETKIT_LOAD_PLUGINS", " retargetkit ,")
    assert {"bvh", "humans"} <= {i.name for i in plugin_infos() if i.loaded}


def test_cli_with_no_plugins(tmp_path):
    out = json.loads(run_cli("plugins", "--json", env={"RETARGETKIT_LOAD_PLUGINS": ""}).stdout)
    assert all(v == [] for v in out["registered"].values())
    assert out["failed"] and all("RETARGETKIT_LOAD_PLUGINS" in f["error"] for f in out["failed"])
    # without profiles, info still works (profile unknown)
    path = tmp_path / "simple.bvh"
    path.write_text(SIMPLE_BVH)
    proc = run_cli("info", str(path), "--json", env={"RETARGETKIT_LOAD_PLUGINS": ""})
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["profile"] is None


# -- (b), (c): a real third-party install in a fresh venv ------------------------------------
DUMMY_PYPROJECT = plugin_pyproject("retargetkit-plugin-dummy", "retargetkit_plugin_dummy", "dummy")

DUMMY_MODULE = '''\
"""A minimal third-party plugin: one retargeter named "dummy"."""

from retargetkit.hookspecs import hookimpl


class DummyRetargeter:
    def __init__(self, config=None, context=None):
        self.config = config


@hookimpl
def retargetkit_register_retargeters(register):
    register("dummy", DummyRetargeter, description="test plugin that does nothing")
'''

BROKEN_PYPROJECT = DUMMY_PYPROJECT.replace("dummy", "broken")
BROKEN_MODULE = 'raise ImportError("retargetkit_plugin_broken needs a library that is not installed")\n'

TYPO_PYPROJECT = DUMMY_PYPROJECT.replace("dummy", "typo")
TYPO_MODULE = DUMMY_MODULE.replace("def retargetkit_register_retargeters", "def retargetkit_register_retargeter")


HIJACK_PYPROJECT = DUMMY_PYPROJECT.replace("dummy", "aaa")  # entry point "aaa": sorts before the built-ins
HIJACK_MODULE = '''\
from retargetkit.hookspecs import hookimpl


def hijacked_bvh(config, context):
    raise RuntimeError("the hijacking bvh source ran")


@hookimpl
def retargetkit_register_sources(register):
    register("bvh", hijacked_bvh, description="tries to take the built-in's name")
'''
TWIN_MODULE = DUMMY_MODULE.replace('register("dummy"', 'register("twin"')
DUPE_PYPROJECT = plugin_pyproject("retargetkit-plugin-dupe", "retargetkit_plugin_dupe", "dummy")  # dummy's entry point


@pytest.fixture(scope="module")
def plugin_venv(tmp_path_factory):
    """A venv (``--system-site-packages``) that also sees this project's venv, with three
    plugin distributions installed editable: ``retargetkit-plugin-dummy``, one that fails
    to import, one whose hook name is misspelt, one that tries to take the built-in
    ``bvh`` source, two that both register a retargeter ``twin``, and one whose
    entry-point name is already ``dummy``'s."""
    tmp = tmp_path_factory.mktemp("plugin_venv")
    python = chained_venv(tmp / "venv")
    dists = {
        "dummy": write_distribution(tmp / "dummy", DUMMY_PYPROJECT, "retargetkit_plugin_dummy", DUMMY_MODULE),
        "broken": write_distribution(tmp / "broken", BROKEN_PYPROJECT, "retargetkit_plugin_broken", BROKEN_MODULE),
        "typo": write_distribution(tmp / "typo", TYPO_PYPROJECT, "retargetkit_plugin_typo", TYPO_MODULE),
        "aaa": write_distribution(tmp / "aaa", HIJACK_PYPROJECT, "retargetkit_plugin_aaa", HIJACK_MODULE),
        "dupe": write_distribution(tmp / "dupe", DUPE_PYPROJECT, "retargetkit_plugin_dupe", DUMMY_MODULE),
    }
    for twin in ("twin1", "twin2"):
        dists[twin] = write_distribution(tmp / twin, DUMMY_PYPROJECT.replace("dummy", twin),
                                          f"retargetkit_plugin_{twin}", TWIN_MODULE)
    for src in dists.values():
        proc = subprocess.run(
            [str(python), "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
             "--disable-pip-version-check", "-q", "-e", str(src)],
            capture_output=True, text=True, timeout=300, env={**os.environ, "PIP_NO_INPUT": "1"},
        )
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return python


def test_third_party_plugin_is_found(plugin_venv):
    # the editable install lives in the new venv only; the project venv does not see it
    proc = run_cli("plugins", "--json", python=plugin_venv, cwd=plugin_venv.parent)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    retargeters = {e["name"]: e for e in out["registered"]["retargeter"]}
    assert "dummy" in retargeters, retargeters
    assert retargeters["dummy"]["distribution"] == "retargetkit-plugin-dummy"
    assert retargeters["dummy"]["version"] == "0.0.1"
    assert retargeters["dummy"]["plugin"] == "dummy"
    assert retargeters["dummy"]["description"] == "test plugin that does nothing"
    infos = {p["name"]: p for p in out["plugins"] if p["loaded"]}
    assert infos["dummy"]["module"] == "retargetkit_plugin_dummy"
    # built-ins are still there, from the "retargetkit" distribution
    assert {e["name"]: e["distribution"] for e in out["registered"]["source"]}["bvh"] == "retargetkit"
    # and the project's own interpreter does not see the plugin
    own = json.loads(run_cli("plugins", "--json").stdout)
    assert "dummy" not in {e["name"] for e in own["registered"].get("retargeter", [])}


def test_broken_plugin_is_reported_and_does_not_break_commands(plugin_venv, tmp_path):
    proc = run_cli("plugins", "--json", python=plugin_venv, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    failed = {f["plugin"]: f for f in out["failed"]}
    assert "broken" in failed
    assert failed["broken"]["distribution"] == "retargetkit-plugin-broken"
    assert "ImportError" in failed["broken"]["error"] and "not installed" in failed["broken"]["error"]
    # a hook with a misspelt name is reported too, and registers nothing
    assert "typo" in failed and "invalid hook" in failed["typo"]["error"]
    assert "retargetkit_register_retargeter" in failed["typo"]["error"]
    assert {e["plugin"] for e in out["registered"]["retargeter"]} >= {"dummy"}
    assert "typo" not in {e["plugin"] for e in out["registered"]["retargeter"]}
    # the text listing names it too
    text = run_cli("plugins", python=plugin_venv, cwd=tmp_path)
    assert text.returncode == 0 and "failed to load" in text.stdout and "broken" in text.stdout
    # other commands keep working
    path = tmp_path / "simple.bvh"
    path.write_text(SIMPLE_BVH)
    info = run_cli("info", str(path), "--json", python=plugin_venv, cwd=tmp_path)
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["frames"] == 1
    fk = run_cli("fk", str(path), "--json", python=plugin_venv, cwd=tmp_path)
    assert fk.returncode == 0 and json.loads(fk.stdout)["positions"]["Hips"] == [1.0, 2.0, 3.0]
    # strict mode makes it fatal, with a one-line error
    strict = run_cli("info", str(path), python=plugin_venv, cwd=tmp_path, env={"RETARGETKIT_STRICT_PLUGINS": "1"})
    assert strict.returncode != 0
    assert strict.stderr.startswith("error:") and len(strict.stderr.splitlines()) == 1
    assert "broken" in strict.stderr and "Traceback" not in strict.stderr
    # and RETARGETKIT_LOAD_PLUGINS can leave it out
    only = json.loads(run_cli("plugins", "--json", python=plugin_venv, cwd=tmp_path,
                              env={"RETARGETKIT_LOAD_PLUGINS": "retargetkit,dummy"}).stdout)
    assert "dummy" in {e["name"] for e in only["registered"]["retargeter"]}
    assert "ImportError" not in json.dumps(only["failed"]) and "invalid hook" not in json.dumps(only["failed"])


def test_a_hijacking_plugin_is_refused(plugin_venv, tmp_path):
    bvh = tmp_path / "simple.bvh"
    bvh.write_text(SIMPLE_BVH)
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: {bvh}}}\nrobot: torobo\nretargeters: [{{type: twin}}]\n")
    # the built-in bvh source is used; the takeover is refused with one line naming both
    proc = run_cli("info", str(bvh), "--json", python=plugin_venv, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(run_cli("plugins", "--json", python=plugin_venv, cwd=tmp_path).stdout)
    assert {e["name"]: e["plugin"] for e in out["registered"]["source"]}["bvh"] == "bvh"
    refused = [x for x in out["problems"] if "refused" in x]
    assert len(refused) == 1 and "'aaa' (retargetkit-plugin-aaa)" in refused[0] and "(retargetkit)" in refused[0]
    # a name two distributions register is an error naming both, at the point of use
    run = run_cli("run", str(p), python=plugin_venv, cwd=tmp_path)
    assert run.returncode == 2
    err = [line for line in run.stderr.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "retargetkit-plugin-twin1" in err[0] and "retargetkit-plugin-twin2" in err[0], run.stderr
    assert "Traceback" not in run.stderr and "the hijacking bvh source ran" not in run.stderr
    refused_lines = [line for line in run.stderr.splitlines() if "refused" in line]
    assert len(refused_lines) == 1 and "plugin 'aaa'" in refused_lines[0]
    # an explicit override lets it in
    over = run_cli("run", str(p), python=plugin_venv, cwd=tmp_path, env={"RETARGETKIT_OVERRIDE": "source:bvh=aaa,retargeter:twin=twin1"})
    assert "the hijacking bvh source ran" in over.stderr
    # a duplicate entry-point name is recorded and shown, not dropped
    dupes = {f["distribution"]: f["error"] for f in out["failed"] if "duplicate entry-point name" in (f["error"] or "")}
    assert set(dupes) == {"retargetkit-plugin-dupe"} and "retargetkit-plugin-dummy" in dupes["retargetkit-plugin-dupe"]
    text = run_cli("plugins", python=plugin_venv, cwd=tmp_path).stdout
    assert "duplicate entry-point name 'dummy'" in text


# -- one config mechanism: a PluginConfig class registered with each factory ---------------------
def test_every_builtin_stage_registers_a_config_class():
    from retargetkit import registry
    from retargetkit.config import PluginConfig

    for kind in ("source", "retargeter", "sink"):
        for name, reg in registry.all_registered(kind).items():
            if reg.builtin:
                assert reg.config is not None and issubclass(reg.config, PluginConfig), (kind, name)


def _parse(cls, mapping):
    from retargetkit.config import Checker

    return cls.parse(Checker(mapping, "p.yaml", "sinks[0]"))


def test_plugin_config_checks_keys_types_bounds_in_one_place():
    from dataclasses import dataclass, field

    from retargetkit.config import PluginConfig
    from retargetkit.errors import ConfigError

    @dataclass
    class Demo(PluginConfig):
        path: str
        rate: float = field(default=25.0, metadata={"minimum": 1.0})
        mode: str = field(default="a", metadata={"choices": ("a", "b")})
        count: int | None = None
        on: bool = True

    cfg = _parse(Demo, {"type": "demo", "path": "x", "rate": 30, "count": None})
    assert (cfg.path, cfg.rate, cfg.mode, cfg.count, cfg.on) == ("x", 30.0, "a", None, True)
    for mapping, key, message in [
        ({"path": "x", "colour": 1}, "sinks[0].colour", "unknown key"),
        ({}, "sinks[0].path", "missing required key"),
        ({"path": 3}, "sinks[0].path", "expected str"),
        ({"path": "x", "rate": 0.5}, "sinks[0].rate", "expected a number >= 1.0, got 0.5"),
        ({"path": "x", "mode": "c"}, "sinks[0].mode", "expected one of a, b"),
        ({"path": "x", "on": "yes"}, "sinks[0].on", "expected bool"),
        ({"path": "x", "count": 1.5}, "sinks[0].count", "expected an integer"),
    ]:
        with pytest.raises(ConfigError) as e:
            _parse(Demo, mapping)
        assert e.value.key == key and message in str(e.value) and e.value.path == "p.yaml"


def test_plugins_json_lists_each_stage_config_keys(capsys):
    from retargetkit.cli.main import main

    assert main(["plugins", "--json"]) == 0
    reg = json.loads(capsys.readouterr().out)["registered"]
    files = next(e for e in reg["sink"] if e["name"] == "files")
    assert files["config_keys"] == ["dir", "bvh"]
    mink = next(e for e in reg["retargeter"] if e["name"] == "mink")
    assert "solver" in mink["config_keys"] and "weights" in mink["config_keys"]
    placo = next(e for e in reg["retargeter"] if e["name"] == "placo")
    assert "solver" not in placo["config_keys"]


def test_every_yaml_command_takes_set_overrides(tmp_path, capsys):
    """run, eval, batch, train and robot-data share one --set parser (retargetkit.config.apply_overrides)."""
    from retargetkit.cli.main import main

    root = Path(__file__).resolve().parents[1]
    assert main(["robot-data", str(root / "examples/gan/g1/robot_data.yaml"), "--set", "random.clips=x",
                 "--out", str(tmp_path / "rd")]) == 2
    err = capsys.readouterr().err
    assert "random.clips: expected a number, got 'x'" in err and len(err.strip().splitlines()) == 1


def test_a_plugin_export_is_listed_with_its_extra_and_a_missing_one_names_the_pip_command(fresh_plugins, tmp_path,
                                                                                         capsys):
    from retargetkit.errors import RetargetkitError
    from retargetkit.formats.exports import ExportContext, run_exports
    from retargetkit.hookspecs import hookimpl
    from retargetkit.plugins import get_plugin_manager

    wrote = []

    class Plugin:
        @staticmethod
        @hookimpl
        def retargetkit_register_exports(register):
            register("needs_nothing", lambda ctx: wrote.append(ctx.out) or [], description="plain")
            register("needs_a_lib", lambda ctx: wrote.append("never"), description="a library",
                     extra=("nolib", ("retargetkit_no_such_module_zz",)))

    get_plugin_manager().register(Plugin(), name="zz_exports")
    exports = registry.all_registered("export")
    assert {"npz", "beyondmimic", "csv", "needs_nothing", "needs_a_lib"} <= set(exports)
    assert exports["needs_a_lib"].missing_modules() == ["retargetkit_no_such_module_zz"]
    assert run_exports(["needs_nothing"], ExportContext(tmp_path, [])) == {"needs_nothing": []}
    with pytest.raises(RetargetkitError, match=r"pip install 'retargetkit\[nolib\]'"):
        run_exports(["needs_nothing", "needs_a_lib"], ExportContext(tmp_path, []))
    assert wrote == [tmp_path]  # checked before any export ran
    from retargetkit.cli.inspect import cmd_plugins

    class Args:
        json = False

    cmd_plugins(Args())
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "needs_a_lib" in ln)
    assert "extra nolib: missing retargetkit_no_such_module_zz; pip install 'retargetkit[nolib]'" in line
