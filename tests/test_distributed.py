"""``warp_mas.distributed``: lights and animation frames on a Dask cluster of two worker processes.

One ``LocalCluster(n_workers=2, threads_per_worker=1, processes=True)`` serves the whole module
(starting one costs about a second and each fresh worker loads Warp). Every result is compared
bit for bit with a local run of the same scene, which the integer (fixed-point) sums of the
lights make possible.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import warp_mas as wm  # noqa: E402
from warp_mas import distributed as wmd  # noqa: E402

from devices import DEVICE  # noqa: E402


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def scene_with_lights(shape, n_lights, seed=0) -> wm.Scene:
    """Opaque and tinted semi-opaque blocks, lights of every falloff, colour and intensity."""
    rng = np.random.default_rng(seed)
    a = np.zeros(shape + (3,), np.float32)
    block = rng.integers(0, 4, size=shape)
    a[block == 1] = 1.0
    a[block == 2] = rng.uniform(0.0, 0.9, size=(int((block == 2).sum()), 3))
    a[rng.random(shape) < 0.6] = 0.0
    falloffs = ("none", "inverse", "inverse_square")
    lights = [wm.PointLight(position=tuple(rng.uniform(0.05, 0.95, len(shape)) * np.array(shape)),
                            color=tuple(rng.uniform(0.2, 1.0, 3)), intensity=float(rng.uniform(0.5, 3.0)),
                            falloff=falloffs[i % 3]) for i in range(n_lights)]
    return wm.Scene(absorption=a, lights=lights, name="distributed")


@pytest.mark.parametrize("method", ["bresenham", "exact"])
@pytest.mark.parametrize("per_light", [True, False])
def test_lights_on_the_cluster_equal_a_local_run(client, method, per_light):
    scene = scene_with_lights((9, 11, 13), 7, seed=1)
    local = wm.propagate(scene, method=method, combine="mean", device=DEVICE, per_light=per_light)
    seen = []
    remote = wm.propagate(scene, method=method, combine="mean", device=DEVICE, per_light=per_light, client=client,
                          progress=lambda done, total: seen.append((done, total)))
    np.testing.assert_array_equal(remote.shading, local.shading)
    if per_light:
        np.testing.assert_array_equal(remote.per_light, local.per_light)
    else:
        assert remote.per_light is None
    assert remote.blackboard is None
    assert remote.stats["work"] == local.stats["work"]
    assert remote.stats["tasks"] > 1 and remote.stats["workers"] == 2
    assert seen[-1] == (7, 7) and [d for d, _ in seen] == sorted(d for d, _ in seen)


@pytest.mark.parametrize("batch_lights", [1, 2, 5])
def test_any_batches_give_the_same_sum(client, batch_lights):
    """Batches of 1, 2 or 5 lights, summed in whatever order the workers finish: one shading."""
    scene = scene_with_lights((30, 34), 9, seed=2)
    local = wm.propagate(scene, method="exact", combine="sum", samples=2, device=DEVICE, per_light=False)
    remote = wmd.propagate_on(client, scene, method="exact", combine="sum", samples=2, device=DEVICE,
                              per_light=False, batch_lights=batch_lights)
    assert remote.stats["tasks"] == -(-9 // batch_lights)
    np.testing.assert_array_equal(remote.shading, local.shading)


def test_one_light(client):
    scene = scene_with_lights((12, 15), 1, seed=3)
    local = wm.propagate(scene, method="bresenham", device=DEVICE)
    remote = wm.propagate(scene, method="bresenham", device=DEVICE, client=client)
    np.testing.assert_array_equal(remote.shading, local.shading)
    np.testing.assert_array_equal(remote.per_light, local.per_light)


def test_the_scene_goes_to_the_cluster_once_as_a_key_that_can_be_recomputed(client, monkeypatch):
    scene = scene_with_lights((8, 9, 10), 6, seed=4)
    scattered, submitted = [], []
    real_scatter, real_submit = client.scatter, client.submit

    def scatter(data, **kwargs):
        scattered.append(data)
        return real_scatter(data, **kwargs)

    def submit(fn, *args, **kwargs):
        submitted.append((fn, args))
        return real_submit(fn, *args, **kwargs)

    monkeypatch.setattr(client, "scatter", scatter)
    monkeypatch.setattr(client, "submit", submit)
    wmd.propagate_on(client, scene, method="exact", device=DEVICE, batch_lights=1)
    assert scattered == []  # a scattered key lost with its worker could not be computed again
    carrying = [fn for fn, args in submitted if any(isinstance(arg, wm.Scene) for arg in args)]
    assert carrying == [wmd._scene_task]  # one task holds the scene; the others get a future
    assert len(submitted) >= 7
    assert set(client.run(_cached).values()) == {0}  # the workers let the scene's device arrays go


def _cached() -> int:
    from warp_mas import distributed

    return len(distributed._CACHE) + len(distributed._PROPAGATORS)


def test_per_light_memory_is_checked_before_anything_runs(client):
    scene = scene_with_lights((10, 10, 10), 4)
    need = wmd.gather_bytes(4, 1000, per_light=True)
    assert need == 1000 * 36 + 4 * 1000 * 12
    before = set(client.who_has())
    with pytest.raises(ValueError, match=r"per_light=True gathers .* max_gather_bytes=10,000"):
        wmd.propagate_on(client, scene, per_light=True, max_gather_bytes=10_000)
    assert set(client.who_has()) <= before  # nothing scattered, nothing submitted
    small = wmd.propagate_on(client, scene, per_light=False, max_gather_bytes=need // 2, device=DEVICE)
    assert small.per_light is None


def test_bad_arguments_are_refused_before_any_work(client):
    scene = scene_with_lights((6, 7), 3)
    with pytest.raises(TypeError, match="client must be a dask.distributed.Client, got str"):
        wm.propagate(scene, client="tcp://127.0.0.1:8786")
    before = set(client.who_has())
    with pytest.raises(ValueError, match="method"):
        wm.propagate(scene, method="raytrace", client=client)
    with pytest.raises(ValueError, match="batch_lights"):
        wmd.propagate_on(client, scene, batch_lights=0)
    assert set(client.who_has()) <= before


def test_light_batches_cover_every_light_once():
    for n, workers, cells, per_light in [(16, 2, 1000, False), (1000, 64, 512**3, True), (5, 8, 10, False),
                                         (7, 1, 1, True), (1000, 64, 512**3, False)]:
        batches = wmd.light_batches(n, workers, cells, per_light=per_light)
        lights = [l for lo, hi in batches for l in range(lo, hi)]
        assert lights == list(range(n))
        if per_light:
            assert max(hi - lo for lo, hi in batches) * cells * 44 <= max(wmd.TASK_BYTES, cells * 44)
    assert len(wmd.light_batches(16, 2, 1000)) == 2 * wmd.BATCHES_PER_WORKER
    # every light's blackboard and shading at 512^3 take 5.9 GB: one light per task ...
    assert wmd.light_batches(1000, 64, 512**3, per_light=True) == [(l, l + 1) for l in range(1000)]
    # ... but a combined-only task sub-batches its lights itself: two tasks per worker
    assert len(wmd.light_batches(1000, 64, 512**3, per_light=False)) == 125


def _worker_pids(client) -> dict:
    return client.run(os.getpid)


def _keys_run_twice(client, prefix="warp-mas-") -> set:
    """Keys of ours the scheduler sent to a worker more than once (its transition log)."""
    def sent(dask_scheduler):
        return [str(t[0]) for t in dask_scheduler.transition_log if t[2] == "processing" and str(t[0]).startswith(prefix)]

    keys = client.run_on_scheduler(sent)
    return {k for k in keys if keys.count(k) > 1}


def test_a_worker_killed_mid_run_loses_and_double_counts_nothing(client):
    """SIGKILL one worker process while it holds a batch: its tasks run again (on the other
    worker, or the one its nanny restarts) and every batch still enters the sum once."""
    scene = scene_with_lights((20, 22, 24), 10, seed=5)
    local = wm.propagate(scene, method="exact", samples=2, device=DEVICE, per_light=False)
    pids = _worker_pids(client)
    killed = []

    def kill_a_busy_worker(done, total):
        if killed:
            return
        busy = [addr for addr, keys in client.processing().items() if keys]
        victim = busy[0] if busy else next(iter(pids))
        os.kill(pids[victim], signal.SIGKILL)
        killed.append(pids[victim])

    remote = wmd.propagate_on(client, scene, method="exact", samples=2, device=DEVICE, per_light=False,
                              batch_lights=1, progress=kill_a_busy_worker)
    assert killed
    assert _keys_run_twice(client, "warp-mas-lights-"), "the kill should have cost work that was done again"
    np.testing.assert_array_equal(remote.shading, local.shading)
    assert remote.stats["work"] == local.stats["work"]
    client.wait_for_workers(2, timeout=60)
    deadline = time.monotonic() + 30
    while killed[0] in _worker_pids(client).values() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert killed[0] not in _worker_pids(client).values()


# -- animation ------------------------------------------------------------------------------------

ANIMATED = """
name = "sliding"
[grid]
shape = [30, 36]
[materials]
glass = [0.3, 0.1, 0.05]
[[objects]]
shape = "box"
min = [26, 0]
max = [30, 36]
[[objects]]
shape = "disk"
center = [16.5, 6.0]
radius = 4.5
material = "glass"
[[objects]]
shape = "box"
min = [8, 26]
max = [12, 30]
[[lights]]
position = [2.5, 18.5]
[[lights]]
position = [3.5, 7.0]
color = [1.0, 0.5, 0.2]
falloff = "inverse"
[render]
frames = 8
[[animation]]
object = 1
keyframes = [{ frame = 0, offset = [0, 0] }, { frame = 7, offset = [-3, 24] }]
[[animation]]
object = 2
keyframes = [{ frame = 2, offset = [0, 0] }, { frame = 6, offset = [5, -8] }]
"""


def _files(folder) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_frames_on_the_cluster_equal_a_local_run(client, tmp_path, method):
    """Chunks of frames, each incremental from its own full first frame, sent back one frame
    per piece: the same EXR files (shading and per-light layers) and the same GIF, byte for byte."""
    from warp_mas.io.exr import read_exr
    from warp_mas.scenefile import loads_scene

    scene = loads_scene(ANIMATED)
    local = wm.animate(scene, tmp_path / "local", method=method, device=DEVICE)
    lines = []
    remote = wmd.animate_on(client, scene, tmp_path / "remote", method=method, device=DEVICE, chunk_frames=3,
                            piece_bytes=1, progress=lines.append)
    assert [r["frame"] for r in remote] == list(range(8))
    # every chunk starts with a full run; a piece that the scheduler moves off its chunk's worker
    # (it may, under load) starts with one too, so only the chunk starts are certain
    assert all(remote[k]["full"] for k in (0, 3, 6)) and not all(r["full"] for r in remote)
    assert [l.split(":")[0] for l in lines] == [f"frame {k:4d}" for k in range(8)]  # in frame order
    for a, b in zip(local, remote):
        assert b["exr"] == str(tmp_path / "remote" / f"sliding_{b['frame']:04d}.exr")
        x, y = read_exr(a["exr"]), read_exr(b["exr"])
        np.testing.assert_array_equal(x.shading, y.shading)
        np.testing.assert_array_equal(x.per_light, y.per_light)
    assert _files(tmp_path / "local").keys() == _files(tmp_path / "remote").keys()
    assert _files(tmp_path / "local")["sliding.gif"] == _files(tmp_path / "remote")["sliding.gif"]
    assert set(client.run(_cached).values()) == {0}


def test_a_failed_distributed_animation_leaves_nothing(client, tmp_path, monkeypatch):
    """The client writes the files; when a write fails part way, it removes what it wrote."""
    import warp_mas.io.exr as exr
    from warp_mas.scenefile import loads_scene

    scene = loads_scene(ANIMATED)
    (tmp_path / "keep.txt").write_text("earlier file")
    real, calls = exr.write_exr, []

    def failing(path, result, **kwargs):
        calls.append(path)
        if len(calls) == 4:
            raise OSError("disk full")
        return real(path, result, **kwargs)

    monkeypatch.setattr(exr, "write_exr", failing)
    with pytest.raises(OSError, match="disk full"):
        wm.animate(scene, tmp_path, method="bresenham", device=DEVICE, client=client)
    assert len(calls) == 4
    assert _files(tmp_path) == {"keep.txt": b"earlier file"}
    with pytest.raises(OSError, match="disk full"):
        calls.clear()
        wm.animate(scene, tmp_path / "new", device=DEVICE, client=client)
    assert not (tmp_path / "new").exists()


def test_a_worker_killed_mid_animation_changes_no_frame(client, tmp_path):
    from warp_mas.io.exr import read_exr
    from warp_mas.scenefile import loads_scene

    scene = loads_scene(ANIMATED)
    local = wm.animate(scene, tmp_path / "local", method="exact", device=DEVICE, preview=None)
    pids = _worker_pids(client)
    killed = []

    def kill_after_the_first_frame(line):
        if not killed:
            # a worker with a piece of frames to lose: running one, or holding one's result that
            # the client has not fetched yet (either way the scheduler must run it again)
            busy = [addr for addr, keys in client.processing().items()
                    if any(str(k).startswith("warp-mas-frames-") for k in keys)]
            holding = [addr for key, addrs in client.who_has().items()
                       if str(key).startswith("warp-mas-frames-") for addr in addrs]
            victim = (busy + holding + list(pids))[0]
            os.kill(pids[victim], signal.SIGKILL)
            killed.append(pids[victim])

    remote = wmd.animate_on(client, scene, tmp_path / "remote", method="exact", device=DEVICE, preview=None,
                            chunk_frames=4, piece_bytes=1, progress=kill_after_the_first_frame)
    assert killed
    assert _keys_run_twice(client, "warp-mas-frames-")
    assert [r["frame"] for r in remote] == list(range(8))
    for a, b in zip(local, remote):
        np.testing.assert_array_equal(read_exr(a["exr"]).shading, read_exr(b["exr"]).shading)
    assert sorted(_files(tmp_path / "remote")) == [f"sliding_{k:04d}.exr" for k in range(8)]
    client.wait_for_workers(2, timeout=60)


def test_a_piece_without_its_propagator_starts_with_a_full_frame():
    """What a piece does on a worker that does not hold its chunk's propagator (the one that
    did died, or the scheduler moved the piece): a full propagation of its first frame, then
    incremental frames -- the frames of an unbroken run. Run here, in this process."""
    from warp_mas.scenefile import loads_scene

    scene = loads_scene(ANIMATED)
    settings = {"method": "exact", "combine": "mean", "samples": 1, "device": DEVICE, "memory_cap_bytes": None,
                "preview": None, "view": "camera", "slice_axis": 0, "look": {"exposure": 0.0, "curve": "clamp", "gamma": 1.0},
                "objects": True, "write_exr": True}
    whole = wmd._frames_task(scene, "run-a", 0, list(range(6)), 0, True, settings)["frames"]
    head = wmd._frames_task(scene, "run-b", 0, [0, 1, 2], 0, False, settings)["frames"]
    assert ("run-b", 0) in wmd._PROPAGATORS  # kept for the chunk's next piece
    wmd._PROPAGATORS.clear()  # what a fresh worker holds
    moved = wmd._frames_task(scene, "run-b", 0, [3, 4, 5], 3, True, settings)["frames"]
    assert [f["record"]["full"] for f in whole] == [True] + [False] * 5
    assert [f["record"]["full"] for f in head + moved] == [True, False, False, True, False, False]
    for a, b in zip(whole, head + moved):
        np.testing.assert_array_equal(a["shading"], b["shading"])
        np.testing.assert_array_equal(a["per_light"], b["per_light"])
    assert not wmd._PROPAGATORS  # the last piece of a chunk lets its propagator go


def test_frame_chunks_are_contiguous_and_cover_every_frame():
    for n, workers, size in [(8, 2, None), (1000, 64, None), (3, 8, None), (10, 2, 3)]:
        chunks = wmd.frame_chunks(n, workers, size)
        assert chunks[0][0] == 0 and chunks[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(chunks, chunks[1:])) and all(hi > lo for lo, hi in chunks)
    assert len(wmd.frame_chunks(1000, 64)) == 64
    assert wmd.frame_chunks(10, 2, 3) == [(0, 3), (3, 6), (6, 9), (9, 10)]
    with pytest.raises(ValueError, match="chunk_frames"):
        wmd.frame_chunks(10, 2, 0)


# -- command line ---------------------------------------------------------------------------------


def test_cli_render_and_animate_on_a_scheduler(client, tmp_path, capsys):
    from pathlib import Path

    from warp_mas.cli import main
    from warp_mas.io.exr import read_exr

    scenes = Path(__file__).resolve().parent.parent / "scenes"
    address = client.scheduler.address
    scene = scenes / "paper_fig14_bulbs.toml"
    assert main(["render", str(scene), "-o", str(tmp_path / "local"), "--device", DEVICE]) == 0
    assert main(["render", str(scene), "-o", str(tmp_path / "remote"), "--device", DEVICE,
                 "--scheduler", address]) == 0
    out = capsys.readouterr().out
    assert f"connected to the Dask scheduler at {address} (2 worker(s))" in out and "Dask worker(s)" in out
    a, b = read_exr(tmp_path / "local" / "paper_fig14_bulbs.exr"), read_exr(tmp_path / "remote" / "paper_fig14_bulbs.exr")
    np.testing.assert_array_equal(a.shading, b.shading)
    np.testing.assert_array_equal(a.per_light, b.per_light)
    anim = scenes / "anim_sliding_glass.toml"
    assert main(["animate", str(anim), "-o", str(tmp_path / "anim"), "--device", DEVICE, "--frames", "3",
                 "--scheduler", address]) == 0
    assert sorted(p.name for p in (tmp_path / "anim").iterdir()) == [
        "anim_sliding_glass.gif", *[f"anim_sliding_glass_{k:04d}.exr" for k in range(3)]]


def test_cli_unreachable_scheduler_is_one_line_and_no_files(tmp_path, capsys):
    from pathlib import Path

    from warp_mas.cli import main

    scene = Path(__file__).resolve().parent.parent / "scenes" / "paper_fig14_bulbs.toml"
    assert main(["render", str(scene), "-o", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9",
                 "--connect-timeout", "0.5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("warp-mas: error: --scheduler 'tcp://127.0.0.1:9': cannot reach") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.filterwarnings("ignore:Port .* is already in use")
def test_the_readme_cluster_example_runs_as_written(tmp_path, monkeypatch):
    """The README's Dask block, as a script would run it (its own LocalCluster)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    blocks = re.findall(r"```python\n(.*?)```", (root / "README.md").read_text(), flags=re.S)
    (code,) = [b for b in blocks if "LocalCluster" in b]
    (tmp_path / "scenes").symlink_to(root / "scenes")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__main__"}
    exec(compile(code, "README.md Dask block", "exec"), namespace)
    assert namespace["result"].per_light is None and len(namespace["records"]) == 4
    assert sorted(p.name for p in (tmp_path / "out" / "anim").iterdir()) == [
        "anim_sliding_glass.gif", *[f"anim_sliding_glass_{k:04d}.exr" for k in range(4)]]


def test_the_brightest_lights_sum_in_the_scene_s_units_on_every_worker(client):
    """Every batch must use the scale of all the scene's lights: a batch scaled for its own few
    lights would wrap its int64 sum around here (40 lights of 1e6 in one cell)."""
    a = np.zeros((5, 6, 3), np.float32)
    lights = [wm.PointLight(position=(2.5, 3.5), intensity=1e6, falloff="inverse_square") for _ in range(40)]
    scene = wm.Scene(a, lights)
    local = wm.propagate(scene, method="exact", combine="sum", device=DEVICE, per_light=False)
    remote = wmd.propagate_on(client, scene, method="exact", combine="sum", device=DEVICE, per_light=False,
                              batch_lights=2)
    np.testing.assert_array_equal(remote.shading, local.shading)
    np.testing.assert_allclose(local.shading[2, 3], 1.6e8, rtol=1e-7)
