"""Robots and worlds: the conversion is reproducible and matches the spec and the SDF files."""
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from jaxnav.sim import diffdrive, mjcf, world

from conftest import HRSE, ROOT, SHARED, require


def test_build_models_reproduces_committed_files(tmp_path):
    require(HRSE)
    subprocess.run([sys.executable, str(ROOT / "models/tools/build_models.py"), "--shared", str(SHARED),
                    "--out", str(tmp_path)], check=True, capture_output=True)
    for rel in ("robots/turtlebot3_burger.xml", "robots/turtlebot3_waffle_pi.xml", "worlds/corridor.xml",
                "worlds/maze.xml"):
        assert (tmp_path / rel).read_text() == (ROOT / "models" / rel).read_text(), rel


def _sdf_state(path):
    w = ET.parse(path).getroot().find("world")
    return {m.get("name"): [float(v) for v in m.find("link/pose").text.split()] for m in w.find("state").findall("model")}


@pytest.mark.parametrize("name,sdf", [("corridor", "turtlebot3_modified_corridor2.world"),
                                      ("maze", "turtlebot3_modified_maze.world")])
def test_world_poses_match_sdf_state_block(name, sdf):
    state = _sdf_state(require(HRSE / sdf))
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models/worlds" / f"{name}.xml"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    checked = 0
    for g in range(m.ngeom):
        gname = m.geom(g).name
        if gname not in state:
            continue
        x, y, z, _, _, yaw = state[gname]
        np.testing.assert_allclose(d.geom_xpos[g], [x, y, z], atol=1e-5)
        mat = d.geom_xmat[g].reshape(3, 3)
        assert abs(np.arctan2(mat[1, 0], mat[0, 0]) - yaw) < 1e-5 or abs(abs(yaw) - np.pi) < 1e-5
        checked += 1
    assert checked == len(state) - 2  # all but the ground plane and the target marker


def test_corridor_facts_from_spec():
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models/worlds/corridor.xml"))
    wall = m.geom("grey_wall_0")
    np.testing.assert_allclose(2 * wall.size, [7.5, 0.2, 2.8])
    cyl = m.geom("unit_cylinder_0")
    assert cyl.type == mujoco.mjtGeom.mjGEOM_CYLINDER
    np.testing.assert_allclose(cyl.size[:2], [0.5, 0.5])
    np.testing.assert_allclose(cyl.pos[:2], [4.81109, 0.631235])
    assert float(m.numeric("target_radius").data[0]) == 0.2


@pytest.mark.parametrize("robot,box,scan,wheel_y,mass", [
    ("burger", (0.140, 0.140, 0.143), (-0.032, 0, 0.182), 0.080, 0.8257),
    ("waffle_pi", (0.266, 0.266, 0.094), (-0.064, 0, 0.132), 0.144, 1.3729)])
def test_robot_models_match_spec(robot, box, scan, wheel_y, mass):
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models/robots" / f"turtlebot3_{robot}.xml"))
    np.testing.assert_allclose(2 * m.geom("base").size, box)
    np.testing.assert_allclose(m.site("base_scan").pos, scan)
    np.testing.assert_allclose(m.body("wheel_left").pos[1], wheel_y)
    np.testing.assert_allclose(m.body("wheel_right").pos[1], -wheel_y)
    np.testing.assert_allclose(m.geom("wheel_left").size[0], 0.033)
    np.testing.assert_allclose(m.body_mass[m.body("base_footprint").id] - 0.005 * (1 + (robot == "waffle_pi")), mass)
    assert m.nmat >= 1  # mjx.ray needs a material


def test_kinematic_and_dynamic_models():
    kin = diffdrive.compose_model("corridor", "waffle_pi", "kinematic")
    dyn = diffdrive.compose_model("corridor", "waffle_pi", "dynamic")
    assert (kin.nq, kin.nu) == (3, 0)
    assert (dyn.nq, dyn.nu) == (9, 2)
    # in kinematic mode nothing of the robot collides; in dynamic mode only wheels/casters touch the floor
    robot_geoms = [g for g in range(kin.ngeom) if kin.geom_group[g] == mjcf.ROBOT_GROUP]
    assert all(kin.geom_contype[g] == 0 and kin.geom_conaffinity[g] == 0 for g in robot_geoms)
    touching = {dyn.geom(g).name for g in range(dyn.ngeom) if dyn.geom_group[g] == mjcf.ROBOT_GROUP and dyn.geom_contype[g]}
    assert touching == {"wheel_left", "wheel_right", "caster_0", "caster_1"}
    assert all(dyn.geom_type[dyn.geom(n).id] == mujoco.mjtGeom.mjGEOM_SPHERE for n in touching)


def test_user_world_and_bad_worlds(tmp_path):
    good = tmp_path / "room.xml"
    good.write_text("""<mujoco><worldbody>
      <geom type="plane" size="5 5 0.1"/>
      <geom name="pillar" type="cylinder" size="0.3 0.5" pos="2 0 0.5"/>
    </worldbody></mujoco>""")
    geoms = world.static_geoms(diffdrive.compose_model(good))
    assert "pillar" in geoms.names
    with pytest.raises(ValueError, match="unknown world"):
        mjcf.world_path("atlantis")
    with pytest.raises(FileNotFoundError):
        mjcf.world_path(tmp_path / "missing.xml")
    mesh = tmp_path / "mesh.xml"
    mesh.write_text("""<mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/></asset>
      <worldbody><geom name="rock" type="mesh" mesh="tet"/></worldbody></mujoco>""")
    with pytest.raises(ValueError, match="rock.*does not support"):
        world.static_geoms(diffdrive.compose_model(mesh))


def test_models_dir_follows_jaxnav_models(tmp_path, monkeypatch):
    """$JAXNAV_MODELS replaces the packaged / checkout models folder for every lookup."""
    import shutil

    copy = tmp_path / "models"
    shutil.copytree(ROOT / "models", copy, ignore=shutil.ignore_patterns("tools"))
    (copy / "worlds" / "maze.xml").rename(copy / "worlds" / "labyrinth.xml")
    monkeypatch.setenv("JAXNAV_MODELS", str(copy))
    assert mjcf.models_dir() == copy
    assert mjcf.world_path("labyrinth") == copy / "worlds" / "labyrinth.xml"
    assert diffdrive.robot_path("burger") == copy / "robots" / "turtlebot3_burger.xml"
    # the names listed are the copy's (labyrinth, not maze), whatever other worlds ship beside them
    with pytest.raises(ValueError, match=r"use one of \['corridor', 'labyrinth', "):
        mjcf.world_path("maze")
    monkeypatch.delenv("JAXNAV_MODELS")
    assert mjcf.models_dir() == ROOT / "models"  # a source checkout: models/ beside the package
