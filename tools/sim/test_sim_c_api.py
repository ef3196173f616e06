"""The C API (libseam_sim_c.so) through ctypes, as the Python trainer uses it.

SEAM_SIM_C_LIB names the library and SEAM_SIM_DEMOS a small seam-demos/1 file, both set by
CTest (tools/sim/CMakeLists.txt). Needs no torch.
"""
import ctypes
import json
import math
import os

import pytest

STATUS_NAMES = ["running", "success", "collision", "out_of_bounds", "dropped", "timeout",
                "invalid_action"]


@pytest.fixture(scope="module")
def lib():
    path = os.environ.get("SEAM_SIM_C_LIB")
    if not path:
        pytest.fail("SEAM_SIM_C_LIB is not set (run through ctest)")
    library = ctypes.CDLL(path)
    library.seam_sim_num_tasks.restype = ctypes.c_int
    for name in ("seam_sim_task_name", "seam_sim_task_prompt"):
        getattr(library, name).restype = ctypes.c_char_p
        getattr(library, name).argtypes = [ctypes.c_int]
    for name in ("seam_sim_task_max_steps", "seam_sim_task_kind", "seam_sim_task_num_routes"):
        getattr(library, name).restype = ctypes.c_int
        getattr(library, name).argtypes = [ctypes.c_int]
    library.seam_sim_episode_new.restype = ctypes.c_void_p
    library.seam_sim_episode_new.argtypes = [ctypes.c_int, ctypes.c_uint64]
    library.seam_sim_episode_state.restype = None
    library.seam_sim_episode_state.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_float)]
    library.seam_sim_episode_step.restype = ctypes.c_int
    library.seam_sim_episode_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_float)]
    library.seam_sim_episode_status.restype = ctypes.c_int
    library.seam_sim_episode_status.argtypes = [ctypes.c_void_p]
    library.seam_sim_episode_steps.restype = ctypes.c_int
    library.seam_sim_episode_steps.argtypes = [ctypes.c_void_p]
    library.seam_sim_render_top_view.restype = ctypes.c_int
    library.seam_sim_render_top_view.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_float), ctypes.c_int,
                                                 ctypes.POINTER(ctypes.c_uint8)]
    library.seam_sim_episode_free.restype = None
    library.seam_sim_episode_free.argtypes = [ctypes.c_void_p]
    library.seam_sim_status_name.restype = ctypes.c_char_p
    library.seam_sim_status_name.argtypes = [ctypes.c_int]
    return library


@pytest.fixture(scope="module")
def demos():
    path = os.environ.get("SEAM_SIM_DEMOS")
    if not path:
        pytest.fail("SEAM_SIM_DEMOS is not set (run through ctest)")
    with open(path) as f:
        return json.load(f)


def state_of(lib, handle):
    out = (ctypes.c_float * 4)()
    lib.seam_sim_episode_state(handle, out)
    return list(out)


def step(lib, handle, action):
    return lib.seam_sim_episode_step(handle, (ctypes.c_float * 3)(*action))


def test_task_queries_match_the_demo_file(lib, demos):
    assert lib.seam_sim_num_tasks() == len(demos["tasks"]) >= 10
    for task in demos["tasks"]:
        i = task["index"]
        assert lib.seam_sim_task_name(i).decode() == task["name"]
        assert lib.seam_sim_task_prompt(i).decode() == task["prompt"]
        assert lib.seam_sim_task_max_steps(i) == task["max_steps"]
        assert lib.seam_sim_task_num_routes(i) == task["num_routes"]
        assert lib.seam_sim_task_kind(i) == (0 if task["kind"] == "reach" else 1)
    n = lib.seam_sim_num_tasks()
    assert lib.seam_sim_task_name(n) is None
    assert lib.seam_sim_task_name(-1) is None
    assert lib.seam_sim_task_max_steps(n) == -1
    assert lib.seam_sim_episode_new(n, 0) is None


def test_status_names(lib):
    assert [lib.seam_sim_status_name(i).decode() for i in range(7)] == STATUS_NAMES
    assert lib.seam_sim_status_name(7).decode() == "unknown"
    assert lib.seam_sim_status_name(-1).decode() == "unknown"


def test_planned_demos_replay_to_success(lib, demos):
    assert demos["episodes"], "the fixture file has no episodes"
    for episode in demos["episodes"]:
        assert episode["outcome"] == "success"
        handle = lib.seam_sim_episode_new(episode["task"], episode["seed"])
        try:
            status = 0
            # A disturbed file (DEMO_FORMAT.md) executed each action plus its perturbation.
            pushes = episode.get("perturbations", [[0.0, 0.0, 0.0]] * len(episode["actions"]))
            for t, (state, action, push) in enumerate(zip(episode["states"], episode["actions"], pushes)):
                assert status == 0, f"episode ended early at step {t}"
                # The file rounds to 6 significant digits; the replay drifts no further.
                assert state_of(lib, handle) == pytest.approx(state, abs=2e-5)
                status = step(lib, handle, [a + p for a, p in zip(action, push)])
            assert lib.seam_sim_status_name(status).decode() == "success"
            assert lib.seam_sim_episode_steps(handle) == len(episode["actions"])
            # A finished episode ignores further steps.
            frozen = state_of(lib, handle)
            assert step(lib, handle, [0.02, 0.0, 0.5]) == status
            assert state_of(lib, handle) == frozen
        finally:
            lib.seam_sim_episode_free(handle)


def test_standing_still_times_out_and_nan_is_invalid(lib):
    handle = lib.seam_sim_episode_new(0, 42)
    try:
        start = state_of(lib, handle)
        assert start[2:] == [0.0, 0.0]
        status = 0
        while status == 0:
            status = step(lib, handle, [0.0, 0.0, 0.0])
        assert lib.seam_sim_status_name(status).decode() == "timeout"
        assert lib.seam_sim_episode_steps(handle) == lib.seam_sim_task_max_steps(0)
    finally:
        lib.seam_sim_episode_free(handle)

    handle = lib.seam_sim_episode_new(0, 42)
    try:
        assert lib.seam_sim_status_name(step(lib, handle, [math.nan, 0.0, 0.0])).decode() == \
            "invalid_action"
        assert lib.seam_sim_status_name(lib.seam_sim_episode_status(handle)).decode() == \
            "invalid_action"
    finally:
        lib.seam_sim_episode_free(handle)


def test_episodes_are_deterministic_per_seed_and_clip_steps(lib):
    a = lib.seam_sim_episode_new(3, 9)
    b = lib.seam_sim_episode_new(3, 9)
    c = lib.seam_sim_episode_new(3, 10)
    try:
        assert state_of(lib, a) == state_of(lib, b)
        assert state_of(lib, a) != state_of(lib, c)
        before = state_of(lib, a)
        step(lib, a, [1.0, 0.0, 0.0])
        after = state_of(lib, a)
        assert after[0] - before[0] == pytest.approx(0.03, abs=1e-6)
    finally:
        for handle in (a, b, c):
            lib.seam_sim_episode_free(handle)
    lib.seam_sim_episode_free(None)


def test_render_top_view_draws_the_effector_and_refuses_bad_input(lib):
    size = 32
    out = (ctypes.c_uint8 * (size * size * 3))()
    state = (ctypes.c_float * 4)(0.0, -0.5, 0.0, 0.0)
    assert lib.seam_sim_render_top_view(0, state, size, out) == 0
    red = [out[3 * i] for i in range(size * size)]
    peak = max(range(size * size), key=lambda i: red[i])
    row, col = divmod(peak, size)
    # Pixel (row, col) samples x = -1 + (col + 0.5) * 2 / size, y = 1 - (row + 0.5) * 2 / size.
    assert abs(-1 + (col + 0.5) * 2 / size - 0.0) <= 2 / size
    assert abs(1 - (row + 0.5) * 2 / size - (-0.5)) <= 2 / size
    sentinel = (ctypes.c_uint8 * 3)(7, 7, 7)
    assert lib.seam_sim_render_top_view(99, state, 8, sentinel) == -1
    assert lib.seam_sim_render_top_view(0, state, 4, sentinel) == -1
    assert lib.seam_sim_render_top_view(0, None, 8, sentinel) == -1
    assert list(sentinel) == [7, 7, 7]
