"""ctypes bindings of the bifurcation simulator (libseam_sim_c.so, tools/sim/sim_c_api.h).

Contract
- ``SimLibrary(path)`` loads the library; ``default_lib_path()`` finds it: $SEAM_SIM_C_LIB,
  then $SEAM_BUILD_DIR (default: the repository's build/)/tools/sim/libseam_sim_c.so, then
  the path named in /tmp/seam_demos/LIB_PATH; None when none exists.
- ``SimEpisode`` is one live episode (status codes as seam::sim::EpisodeStatus).
- ``TopViewCamera(sim, size)`` renders the suite's top-view camera (tools/sim/top_view.h)
  for a batch of (task, raw state) pairs: uint8 [B, size, size, 3], the very bytes the
  evaluator sends the server; ``model_pixels`` turns them into the prefix's float input
  [B, 1, 3, size, size] exactly as the server does for an image already at the model's size
  (x / 255 · 2 − 1 in float32, no resampling).
- One implementation of the world: nothing here re-implements the simulator in Python.
Thread-safety: a SimLibrary may be shared; an episode or a camera belongs to one thread.
"""

import ctypes
import os
from typing import Optional, Sequence

import numpy as np
import torch

LIB_PATH_FILE = "/tmp/seam_demos/LIB_PATH"
STATUS_RUNNING = 0
STATUS_SUCCESS = 1


class SimLibrary:
    """ctypes bindings of libseam_sim_c.so."""

    def __init__(self, path: str):
        self.path = path
        lib = ctypes.CDLL(path)
        lib.seam_sim_num_tasks.restype = ctypes.c_int
        lib.seam_sim_task_name.argtypes = [ctypes.c_int]
        lib.seam_sim_task_name.restype = ctypes.c_char_p
        lib.seam_sim_task_prompt.argtypes = [ctypes.c_int]
        lib.seam_sim_task_prompt.restype = ctypes.c_char_p
        lib.seam_sim_task_max_steps.argtypes = [ctypes.c_int]
        lib.seam_sim_task_max_steps.restype = ctypes.c_int
        lib.seam_sim_episode_new.argtypes = [ctypes.c_int, ctypes.c_uint64]
        lib.seam_sim_episode_new.restype = ctypes.c_void_p
        lib.seam_sim_episode_state.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_float)]
        lib.seam_sim_episode_state.restype = None
        lib.seam_sim_episode_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_float)]
        lib.seam_sim_episode_step.restype = ctypes.c_int
        lib.seam_sim_episode_free.argtypes = [ctypes.c_void_p]
        lib.seam_sim_episode_free.restype = None
        lib.seam_sim_status_name.argtypes = [ctypes.c_int]
        lib.seam_sim_status_name.restype = ctypes.c_char_p
        lib.seam_sim_render_top_view.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_float), ctypes.c_int,
                                                 ctypes.POINTER(ctypes.c_uint8)]
        lib.seam_sim_render_top_view.restype = ctypes.c_int
        self.lib = lib

    def num_tasks(self) -> int:
        return int(self.lib.seam_sim_num_tasks())

    def task_name(self, task: int) -> str:
        return self.lib.seam_sim_task_name(task).decode()

    def task_prompt(self, task: int) -> str:
        return self.lib.seam_sim_task_prompt(task).decode()

    def task_max_steps(self, task: int) -> int:
        return int(self.lib.seam_sim_task_max_steps(task))

    def status_name(self, status: int) -> str:
        return self.lib.seam_sim_status_name(status).decode()


class SimEpisode:
    """One simulator episode; frees its handle when closed or collected."""

    def __init__(self, sim: SimLibrary, task: int, seed: int):
        self.sim = sim
        self.handle = sim.lib.seam_sim_episode_new(task, ctypes.c_uint64(seed))
        if not self.handle:
            raise ValueError(f"no episode for task {task}")
        self.status = STATUS_RUNNING
        self._state = (ctypes.c_float * 4)()
        self._action = (ctypes.c_float * 3)()

    def state(self) -> np.ndarray:
        self.sim.lib.seam_sim_episode_state(self.handle, self._state)
        return np.frombuffer(self._state, dtype=np.float32).copy()

    def step(self, action: Sequence[float]) -> int:
        for i in range(3):
            self._action[i] = float(action[i])
        self.status = int(self.sim.lib.seam_sim_episode_step(self.handle, self._action))
        return self.status

    def close(self) -> None:
        if self.handle:
            self.sim.lib.seam_sim_episode_free(self.handle)
            self.handle = None

    def __del__(self):
        self.close()


class TopViewCamera:
    """The top-view camera of the suite, rendered by the simulator library."""

    def __init__(self, sim: SimLibrary, size: int):
        self.sim = sim
        self.size = size
        self._state = (ctypes.c_float * 4)()

    def render(self, tasks: Sequence[int], raw_states: np.ndarray) -> np.ndarray:
        """uint8 [B, size, size, 3] for B (task, state) pairs; ValueError on a bad task or size."""
        out = np.empty((len(tasks), self.size, self.size, 3), dtype=np.uint8)
        for i, (task, state) in enumerate(zip(tasks, np.asarray(raw_states, dtype=np.float32))):
            for k in range(4):
                self._state[k] = float(state[k])
            pixels = out[i].ctypes.data_as(ctypes.POINTER(ctypes.c_uint8))
            if self.sim.lib.seam_sim_render_top_view(int(task), self._state, self.size, pixels) != 0:
                raise ValueError(f"cannot render the top view of task {task} at size {self.size}")
        return out

    @staticmethod
    def model_pixels(rgb: np.ndarray) -> torch.Tensor:
        """float32 [B, 1, 3, S, S] in [-1, 1] from uint8 [B, S, S, 3] (the server's copy path)."""
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(0, 3, 1, 2).to(torch.float32)
        return (x / 255.0 * 2.0 - 1.0).unsqueeze(1).contiguous()


def default_lib_path() -> Optional[str]:
    path = os.environ.get("SEAM_SIM_C_LIB")
    if path:
        return path
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    built = os.path.join(os.environ.get("SEAM_BUILD_DIR", os.path.join(repo, "build")), "tools", "sim",
                         "libseam_sim_c.so")
    if os.path.isfile(built):
        return built
    if os.path.isfile(LIB_PATH_FILE):
        with open(LIB_PATH_FILE) as f:
            return f.read().strip() or None
    return None
