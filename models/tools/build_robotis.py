"""Writes models/worlds/robotis_stage{1,2,3,4}.xml from the ROBOTIS Gazebo files (shared/data/robotis/).

Walls come from the `<link>` poses and `<box><size>` of turtlebot3_square_model.sdf /
turtlebot3_plaza_model.sdf, the cylinders from the stage worlds; the task data (start pose,
goal rules, rewards, obstacle motion) from shared/spec/robotis_dqn.md goes into `<custom>`.
Moving cylinders are mocap bodies: `jaxnav.envs.robotis` poses them every step and the
lidar sees them there. Stage 4's cylinders (length 0.25, model pose z = 0 in the .world) rest
on the floor (centre z = 0.125) as Gazebo's physics puts them.

    python models/tools/build_robotis.py [DATA_DIR]
"""
import math
import pathlib
import sys
import xml.etree.ElementTree as ET

HERE = pathlib.Path(__file__).resolve().parents[1] / "worlds"
DATA = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else pathlib.Path("/work/shared/data/robotis")

LEGS_1 = [(-0.005, -0.012, 1.5, 0.8), (-0.01, 0.007, 0.5, 1.5), (-0.008, -0.002, -0.3, 1.3),
          (-0.007, -0.005, -1.0, 0.8), (-0.01, 0.007, -2.0, 1.5), (-0.002, -0.007, -2.2, 0.8),
          (0.004, -0.011, -1.8, -0.3), (0.003, -0.007, -1.5, -1.0), (0.009, 0.007, -0.6, -0.3),
          (0.011, -0.011, 0.5, -1.4), (0.006, -0.006, 1.1, -2.0), (0.009, 0.01, 2.0, -1.0),
          (-0.008, 0.01, 1.2, 0.0), (-0.007, 0.005, 0.5, 0.5), (0.017, 0.008, 2.2, 1.3),
          (-0.002, 0.007, 2.0, 2.0)]
LEGS_2 = [(0.007, -0.001, -1.3, -2.1), (0.009, 0.009, -0.4, -1.2), (-0.006, 0.006, -1.0, -0.6),
          (0.008, -0.001, -0.2, -0.7), (0.013, -0.013, 1.1, -2.0), (0.009, 0.01, 2.0, -1.0),
          (-0.008, 0.01, 1.2, 0.0), (-0.007, 0.02, 0.5, 2.0), (-0.026, -0.002, -2.1, 1.8),
          (0.016, -0.016, -0.5, 0.2), (-0.004, -0.023, -0.9, -2.1), (-0.011, 0.001, -2.0, -2.0)]
GOALS_4_X = [0.6, 1.9, 0.5, 0.2, -0.8, -1, -1.9, 0.5, 2, 0.5, 0, -0.1, -2]
GOALS_4_Y = [0, -0.5, -1.9, 1.5, -0.9, 1, 1.1, -1.5, 1.5, 1.8, -1, 1.6, -0.8]
SPOTS = [(0.6, 0.6), (0.6, -0.6), (-0.6, 0.6), (-0.6, -0.6)]


def fmt(*v):
    return " ".join(f"{x:.6g}" for x in v)


def walls(sdf):
    out = []
    for link in ET.parse(DATA / sdf).getroot().iter("link"):
        x, y, _, _, _, yaw = (float(v) for v in link.find("pose").text.split())
        sx, sy, sz = (float(v) for v in link.find(".//collision//size").text.split())
        out.append((link.get("name"), x, y, yaw, sx / 2, sy / 2, sz / 2))
    return out


def world(stage):
    plaza = stage == 4
    root = ET.Element("mujoco", model=f"robotis_stage{stage}")
    ET.SubElement(root, "compiler", angle="radian")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "material", name="obstacle", rgba="0.75 0.72 0.65 1")
    ET.SubElement(asset, "material", name="floor", rgba="0.55 0.57 0.6 1")
    custom = ET.SubElement(root, "custom")

    def num(name, *data):
        ET.SubElement(custom, "numeric", name=name, data=fmt(*data))

    num("target_radius", 0.15)
    num("start_pose", -0.7 if plaza else 0.0, 0.0, 0.0)
    num("first_goal", 0.6, 0.0)
    num("state_size", 26 if stage == 1 else 28)
    rewards = {1: (-200, 200, 0, 0.5), 2: (-150, 200, 0, 0.5), 3: (-150, 200, 0, 0.5), 4: (-500, 1000, -5, 0.5)}
    num("collision_reward", rewards[stage][0])
    num("goal_reward", rewards[stage][1])
    num("near_reward", rewards[stage][2])
    num("near_range", rewards[stage][3])
    if plaza:
        num("goal_list_x", *GOALS_4_X)
        num("goal_list_y", *GOALS_4_Y)
    else:
        num("goal_grid", -1.2, 1.2, 0.1)                 # randrange(-12, 13) / 10 on both axes
        num("goal_exclude", *[c for s in SPOTS + [(0.0, 0.0)] for c in s])
        num("goal_exclude_margin", 0.4)
        num("goal_last_margin", 1.0)
    if stage == 3:
        num("obstacle_rotation", 0.5)                    # rad/s about the origin, all mocap obstacles
    if plaza:
        num("obstacle_tick", 0.1)
        num("obstacle_1_legs", *[c for leg in LEGS_1 for c in leg])
        num("obstacle_2_legs", *[c for leg in LEGS_2 for c in leg])
    wb = ET.SubElement(root, "worldbody")
    ET.SubElement(wb, "geom", name="floor", type="plane", size="10 10 0.1", material="floor", contype="3",
                  conaffinity="3")
    for name, x, y, yaw, hx, hy, hz in walls("turtlebot3_plaza_model.sdf" if plaza else "turtlebot3_square_model.sdf"):
        ET.SubElement(wb, "geom", name=name, type="box", size=fmt(hx, hy, hz), pos=fmt(x, y, hz),
                      euler=fmt(0, 0, yaw), material="obstacle")
    if stage == 2:
        for i, (x, y) in enumerate(SPOTS):
            ET.SubElement(wb, "geom", name=f"obstacle_{i + 1}", type="cylinder", size="0.15 0.25",
                          pos=fmt(x, y, 0.25), material="obstacle")
    if stage == 3:
        for i, (x, y) in enumerate(SPOTS):
            body = ET.SubElement(wb, "body", name=f"obstacle_{i + 1}", mocap="true", pos=fmt(x, y, 0.25))
            ET.SubElement(body, "geom", type="cylinder", size="0.15 0.25", material="obstacle")
    if plaza:
        for i, (x, y) in enumerate([(2.0, 2.0), (-2.0, -2.0)]):
            body = ET.SubElement(wb, "body", name=f"obstacle_{i + 1}", mocap="true", pos=fmt(x, y, 0.125))
            ET.SubElement(body, "geom", type="cylinder", size="0.12 0.125", material="obstacle")
    ET.indent(root)
    src = "turtlebot3_stage_%d.world" % stage
    return f"<!-- robotis_stage{stage}: written by models/tools/build_robotis.py from shared/data/robotis/{src} -->\n" \
        + ET.tostring(root, encoding="unicode") + "\n"


if __name__ == "__main__":
    for s in (1, 2, 3, 4):
        (HERE / f"robotis_stage{s}.xml").write_text(world(s))
        print("wrote", HERE / f"robotis_stage{s}.xml")
