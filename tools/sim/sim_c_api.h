/* A C API over the bifurcation simulator, for Python's ctypes (libseam_sim_c.so): the
 * trainer runs closed-loop checks on the very simulator the evaluator uses.
 *
 * Contract
 * - Tasks are 0-based indices into the suite (T1 is 0). Strings returned are static and
 *   owned by the library. An out-of-range index gives NULL / -1.
 * - An episode handle comes from seam_sim_episode_new and is released by
 *   seam_sim_episode_free (NULL is accepted). State is 4 floats [x, y, gripper, holding];
 *   an action is 3 floats [dx, dy, dgrip] with the simulator's clipping.
 * - seam_sim_episode_step returns the episode's status as an int: 0 running, 1 success,
 *   2 collision, 3 out_of_bounds, 4 dropped, 5 timeout, 6 invalid_action (the values of
 *   seam::sim::EpisodeStatus; seam_sim_status_name spells them), or -1 for a NULL handle.
 * - Nothing here throws or aborts on bad input beyond NULL pointers to the float arrays.
 * Thread-safety: the task queries are safe from any thread; one handle per thread.
 */
#ifndef SEAM_CLIENT_SIM_SIM_C_API_H_
#define SEAM_CLIENT_SIM_SIM_C_API_H_

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SEAM_SIM_API __attribute__((visibility("default")))

typedef struct SeamSimEpisode SeamSimEpisode;

SEAM_SIM_API int seam_sim_num_tasks(void);
SEAM_SIM_API const char* seam_sim_task_name(int task);
SEAM_SIM_API const char* seam_sim_task_prompt(int task);
SEAM_SIM_API int seam_sim_task_max_steps(int task);
/* 0 reach, 1 pick_place; -1 out of range. */
SEAM_SIM_API int seam_sim_task_kind(int task);
SEAM_SIM_API int seam_sim_task_num_routes(int task);

SEAM_SIM_API SeamSimEpisode* seam_sim_episode_new(int task, uint64_t seed);
SEAM_SIM_API void seam_sim_episode_state(const SeamSimEpisode* episode, float* out4);
SEAM_SIM_API int seam_sim_episode_step(SeamSimEpisode* episode, const float* action3);
SEAM_SIM_API int seam_sim_episode_status(const SeamSimEpisode* episode);
SEAM_SIM_API int seam_sim_episode_steps(const SeamSimEpisode* episode);
SEAM_SIM_API void seam_sim_episode_free(SeamSimEpisode* episode);

SEAM_SIM_API int seam_sim_render_top_view(int task, const float* state4, int size, uint8_t* out_rgb);

/* "running", "success", ...; "unknown" for any other value. */
SEAM_SIM_API const char* seam_sim_status_name(int status);

#ifdef __cplusplus
}
#endif

#endif /* SEAM_CLIENT_SIM_SIM_C_API_H_ */
