"""The lidar against CPU MuJoCo's mj_ray, on random worlds and random poses (misses included)."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxnav.sim import diffdrive, lidar, world

CFG = lidar.LidarConfig(num_beams=36, angle_min=-np.pi, angle_max=np.pi * 34 / 36, range_min=0.0,
                        range_max=30.0, noise_sigma=0.0)
TOL = 1e-4


def random_world(seed: int) -> str:
    rng = np.random.default_rng(seed)
    geoms = ['<geom name="floor" type="plane" size="20 20 0.1"/>']

    def xy():
        return rng.uniform(-6, 6, 2)
    for i in range(6):   # boxes at any yaw, some too low or too high for the scan plane
        x, y = xy()
        sx, sy, sz = rng.uniform(0.1, 1.0, 3)
        z = rng.choice([sz, rng.uniform(-0.5, 1.0)])
        geoms.append(f'<geom name="box{i}" type="box" size="{sx} {sy} {sz}" pos="{x} {y} {z}" euler="0 0 {rng.uniform(-3, 3)}"/>')
    for i in range(4):
        x, y = xy()
        r, h = rng.uniform(0.1, 0.6), rng.uniform(0.05, 0.8)
        geoms.append(f'<geom name="cyl{i}" type="cylinder" size="{r} {h}" pos="{x} {y} {rng.uniform(-0.3, 0.9)}"/>')
    for i in range(4):
        x, y = xy()
        geoms.append(f'<geom name="sph{i}" type="sphere" size="{rng.uniform(0.1, 0.7)}" pos="{x} {y} {rng.uniform(-0.3, 0.6)}"/>')
    for i in range(3):
        x, y = xy()
        geoms.append(f'<geom name="cap{i}" type="capsule" size="{rng.uniform(0.1, 0.4)} {rng.uniform(0.05, 0.5)}" '
                     f'pos="{x} {y} {rng.uniform(-0.2, 0.6)}"/>')
    x, y = xy()
    geoms.append(f'<geom name="ell" type="ellipsoid" size="0.6 0.3 0.4" pos="{x} {y} 0.2" euler="0 0 {rng.uniform(-3, 3)}"/>')
    x, y = xy()   # tilted geoms take the 3-D fallback in the planar caster
    geoms.append(f'<geom name="tilted_box" type="box" size="0.5 0.2 0.4" pos="{x} {y} 0.3" euler="0.4 0.3 1.0"/>')
    x, y = xy()
    geoms.append(f'<geom name="tilted_cap" type="capsule" size="0.2 0.5" pos="{x} {y} 0.3" euler="1.2 0 0.5"/>')
    geoms.append(f'<geom name="wall_plane" type="plane" size="3 1 0.1" pos="7.5 0 0.5" zaxis="-1 0 0"/>')
    body = "\n      ".join(geoms)
    return f'<mujoco><compiler angle="radian"/><worldbody>\n      {body}\n    </worldbody></mujoco>'


def _scan_pose_batch(m, rng, n, tilt):
    d = mujoco.MjData(m)
    sid = m.site("base_scan").id
    origins, frames, poses, refs = [], [], [], []
    for _ in range(n):
        x, y, yaw = rng.uniform(-7, 7), rng.uniform(-7, 7), rng.uniform(-np.pi, np.pi)
        if tilt:
            d.qpos[:3] = [x, y, rng.uniform(0.0, 0.1)]
            axis = rng.normal(size=3)
            quat = np.zeros(4)
            mujoco.mju_axisAngle2Quat(quat, axis / np.linalg.norm(axis), rng.uniform(0, 0.4))
            d.qpos[3:7] = quat
        else:
            d.qpos[:3] = [x, y, yaw]
        mujoco.mj_forward(m, d)
        origins.append(d.site_xpos[sid].copy())
        frames.append(d.site_xmat[sid].reshape(3, 3).copy())
        poses.append(yaw)
        refs.append(lidar.mj_ray_scan(m, d, "base_scan", CFG))
    return np.array(origins), np.array(frames), np.array(poses), np.array(refs)


@pytest.fixture(scope="module", params=[0, 1, 2])
def world_file(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("worlds") / f"random{request.param}.xml"
    path.write_text(random_world(request.param))
    return path, request.param


def test_planar_caster_matches_mj_ray(world_file):
    path, seed = world_file
    m = diffdrive.compose_model(path, "waffle_pi", "kinematic")
    scan_z = diffdrive.robot_geometry(m).scan_offset[2]
    lid = lidar.Lidar(CFG, world.static_geoms(m), scan_height=scan_z)
    origins, _, yaws, ref = _scan_pose_batch(m, np.random.default_rng(100 + seed), 200, tilt=False)
    raw = jax.jit(jax.vmap(lid.cast_planar))(jnp.asarray(origins[:, 0], jnp.float32),
                                             jnp.asarray(origins[:, 1], jnp.float32), jnp.asarray(yaws, jnp.float32))
    got = np.asarray(CFG.finalize(raw))
    want = np.asarray(CFG.finalize(jnp.asarray(ref)))
    assert np.isinf(ref).any() and np.isfinite(ref).any()  # the test covers hits and misses
    np.testing.assert_allclose(got, want, atol=TOL, rtol=0)


def test_3d_caster_matches_mj_ray_when_tilted(world_file):
    path, seed = world_file
    m = diffdrive.compose_model(path, "waffle_pi", "dynamic")
    lid = lidar.Lidar(CFG, world.static_geoms(m))
    origins, frames, _, ref = _scan_pose_batch(m, np.random.default_rng(200 + seed), 150, tilt=True)
    raw = jax.jit(jax.vmap(lid.cast_3d))(jnp.asarray(origins, jnp.float32), jnp.asarray(frames, jnp.float32))
    got = np.asarray(CFG.finalize(raw))
    want = np.asarray(CFG.finalize(jnp.asarray(ref)))
    assert (ref < 1.0).any()  # tilted beams reach the floor
    np.testing.assert_allclose(got, want, atol=TOL, rtol=0)


def test_presets_and_finalize():
    a = lidar.HRSE.angles
    assert len(a) == 24 and a[0] == pytest.approx(-1.5707) and a[-1] == pytest.approx(1.5707)
    np.testing.assert_allclose(np.diff(a), 3.1414 / 23)
    r = lidar.ROBOTIS.angles
    assert len(r) == 24 and r[0] == 0 and r[-1] == pytest.approx(2 * np.pi * 23 / 24)
    assert lidar.LidarConfig(reverse=True).angles[0] == pytest.approx(1.5707)
    out = lidar.HRSE.finalize(jnp.array([np.inf, 5.0, 0.05, 1.0]))
    np.testing.assert_allclose(out, [3.5, 3.5, 0.12, 1.0])
    noisy = lidar.HRSE.finalize(jnp.full(10000, 2.0), jax.random.normal(jax.random.PRNGKey(0), (10000,)))
    assert abs(float(jnp.std(noisy)) - 0.01) < 1e-3 and abs(float(jnp.mean(noisy)) - 2.0) < 1e-3
    for bad in (dict(num_beams=0), dict(range_min=4.0), dict(noise_sigma=-1.0)):
        with pytest.raises(ValueError):
            lidar.LidarConfig(**bad)
