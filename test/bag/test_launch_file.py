"""launch/eha_graph.launch.xml, checked against a colcon install in a temp prefix (the launch
packages are not wheels here, so it is not run): it parses, is installed under share/, and every
executable, parameter file and default file it names exists in the install; every parameter it
sets on a node is one that node's installed code declares (its name as a string literal in the
executable's module or in the shared node plumbing, nodes/*.py)."""
import ast
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "launch" / "eha_graph.launch.xml"


def executables():
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "EXECUTABLES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("no EXECUTABLES in setup.py")


def substitute(text, share, args):
    """The two substitutions the file uses for paths: find-pkg-share and var (arg defaults)."""
    text = re.sub(r"\$\(var (\w+)\)", lambda m: args[m.group(1)], text)
    return text.replace("$(find-pkg-share eha_ftc_ros)", str(share))


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    if shutil.which("colcon") is None:
        pytest.skip("colcon not installed")
    tmp = tmp_path_factory.mktemp("colcon_launch")
    r = subprocess.run(["colcon", "build", "--base-paths", str(REPO), "--build-base", str(tmp / "build"),
                        "--install-base", str(tmp / "install")], cwd=tmp, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return tmp / "install" / "eha_ftc_ros"


def test_launch_file_names_only_what_the_install_has(install):
    share = install / "share" / "eha_ftc_ros"
    installed = share / "launch" / LAUNCH.name
    assert installed.is_file() and installed.read_text() == LAUNCH.read_text()
    root = ET.parse(installed).getroot()
    assert root.tag == "launch"
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    assert {"mode", "rate_hz", "ftc", "record", "gains", "scenario"} <= set(args)
    assert all(a.get("description") for a in root.findall("arg"))
    exes = executables()
    site = next(install.glob("lib/python3*/site-packages"))
    # the shared node plumbing (params.py declares the common parameters since the node-layer split)
    common = "".join(f.read_text() for f in sorted((site / "eha_ftc_ros" / "nodes").glob("*.py")))
    nodes = root.findall("node")
    assert {n.get("exec") for n in nodes} >= {"plant", "fault_injector", "estimator", "controller", "record"}
    for node in nodes:
        exe = node.get("exec")
        assert node.get("pkg") == "eha_ftc_ros"
        assert exe in exes and (install / "lib" / "eha_ftc_ros" / exe).is_file(), exe
        module = exes[exe].split(":")[0]
        source = (site / Path(*module.split("."))).with_suffix(".py").read_text() + common
        for param in node.findall("param"):
            if param.get("from") is not None:
                path = Path(substitute(param.get("from"), share, args))
                assert path.is_file(), path
                doc = yaml.safe_load(path.read_text())
                assert node.get("name") in doc and "ros__parameters" in doc[node.get("name")], path
                continue
            name = param.get("name")
            if name == "use_sim_time":  # declared by rclpy itself; the launch argument of the same name
                assert param.get("value") == "$(var use_sim_time)"
                continue
            assert f'"{name}"' in source, f"{exe} declares no parameter {name!r}"
            value = substitute(param.get("value"), share, args)
            if name == "scenario":
                assert Path(value).is_file(), value
    for name, default in args.items():
        if default.startswith("$(find-pkg-share"):
            assert Path(substitute(default, share, args)).is_file(), (name, default)


def test_launch_file_records_a_lockstep_run_whole():
    """record:=true gives the plant the recorder's ready gate (as run_scenario does: the plant starts
    sample 0 once the recorder has matched every topic), and the recorder expects exactly the
    topics run_scenario expects for the default scenario and gains."""
    from eha_ftc_ros.cli.run_scenario import READY_TOPIC, expected_topics
    from eha_ftc_ros.core.simulate import Scenario, load_setup
    root = ET.parse(LAUNCH).getroot()
    plants = [n for n in root.findall("node") if n.get("exec") == "plant"]
    assert {(n.get("if"), n.get("unless")) for n in plants} == {(None, "$(var record)"), ("$(var record)", None)}
    gated = next(n for n in plants if n.get("if"))
    gated = {p.get("name"): p.get("value") for p in gated.findall("param")}
    plain = next(n for n in plants if n.get("unless"))
    plain = {p.get("name"): p.get("value") for p in plain.findall("param")}
    assert yaml.safe_load(gated.pop("wait_for_subscribers")) == [f"{READY_TOPIC}:1"]
    assert gated == plain
    rec = next(n for n in root.findall("node") if n.get("exec") == "record")
    rec = {p.get("name"): p.get("value") for p in rec.findall("param")}
    assert rec["ready_topic"] == READY_TOPIC
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    for sensor, scenario in (("rod_pressure", "paper.yaml"), ("head_pressure", "paper_head_fault.yaml")):
        setup = load_setup(Scenario.from_yaml(REPO / "config" / "scenarios" / scenario))
        got = re.sub(r"\$\(var (\w+)\)", lambda m: {**args, "faulty_sensor": sensor}[m.group(1)], rec["expect_topics"])
        assert yaml.safe_load(got) == expected_topics(setup), sensor   # with scenario:= that scenario, gains:= its gains
