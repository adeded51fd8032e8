"""Every package under src/ is a standard ament package (SPEC section 2)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (REPO / "src").glob("*/package.xml"))
EXPECTED = {"mhmr_interfaces", "mhmr_common", "mhmr_world", "mhmr_agents", "trust_server",
            "allocator", "mhmr_bringup", "mhmr_lab"}
#: packages with no ROS in them: the shared core and the experiment side (SPEC section 2)
ROS_FREE = {"mhmr_common", "mhmr_lab"}


def test_all_packages_present():
    assert {p.name for p in PACKAGES} >= EXPECTED


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.name)
def test_package_xml_is_valid_format_3(pkg):
    package = parse_package(str(pkg / "package.xml"), warnings=(warnings := []))
    package.validate()
    assert package.package_format == 3
    assert package.name == pkg.name
    assert not warnings, warnings
    build_type = package.get_build_type()
    if (pkg / "setup.py").exists():
        assert build_type == "ament_python"
        assert (pkg / "resource" / pkg.name).is_file()
        assert (pkg / pkg.name / "__init__.py").is_file()
        assert f"$base/lib/{pkg.name}" in (pkg / "setup.cfg").read_text()
        deps = {d.name for d in package.exec_depends}
        if pkg.name not in ROS_FREE:
            assert {"rclpy", "mhmr_interfaces", "mhmr_common"} <= deps
    else:
        assert build_type == "ament_cmake"
        assert "rosidl_interface_packages" in [g.name for g in package.member_of_groups]


ENTRY_POINTS = {
    "mhmr_world": {"world_node = mhmr_world.node:main"},
    "mhmr_agents": {"agent_node = mhmr_agents.node:main", "agents_node = mhmr_agents.node:main_single"},
    "trust_server": {"trust_server_node = trust_server.node:main"},
    "allocator": {"allocator_node = allocator.node:main"},
    "mhmr_bringup": {"mhmr = mhmr_bringup.cli:main"},
}


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_console_scripts_declared(name):
    tree = ast.parse((REPO / "src" / name / "setup.py").read_text())
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert ENTRY_POINTS[name] <= strings
