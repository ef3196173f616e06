#include "tools/seam_eval/eval_json.h"

#include <cmath>
#include <ctime>

namespace seam::eval {
namespace {

using json = nlohmann::ordered_json;

double Round6(double value) { return std::round(value * 1e6) / 1e6; }

json SmoothnessFields(const SmoothnessMetrics& m) {
  return {{"BJ", m.boundary_jerk},
          {"IJ", m.interior_jerk},
          {"CD", m.chunk_discontinuity},
          {"AV_b", m.boundary_accel_variance},
          {"boundary_count", m.boundary_count},
          {"interior_count", m.interior_count}};
}

json OptionalNumber(const std::optional<double>& value) { return value ? json(*value) : json(nullptr); }

std::string TaskName(int task) {
  const auto& suite = sim::TaskSuite();
  return task >= 0 && static_cast<size_t>(task) < suite.size() ? suite[static_cast<size_t>(task)].name : "";
}

json TimingToJson(const TimingSummary& t) {
  return {{"chunk_ms", t.chunk_ms},
          {"step_ms", t.step_ms},
          {"extra_ms_per_step", OptionalNumber(t.extra_ms_per_step)},
          {"d_cost", OptionalNumber(t.d_cost)},
          {"guidance_ms_per_step", t.guidance_ms_per_step},
          {"total_ms", t.total_ms},
          {"queue_ms", t.queue_ms},
          {"prefix_ms", t.prefix_ms},
          {"latency_ms", t.latency_ms},
          {"blocked_ms", t.blocked_ms},
          {"num_steps", t.num_steps},
          {"queries", t.queries},
          {"guided_queries", t.guided_queries},
          {"skipped", t.skipped},
          {"queries_per_step", t.queries_per_step},
          {"denoise_ms_per_control_step", t.denoise_ms_per_control_step}};
}

json MetadataToJson(const seam::v1::ModelMetadata& m) {
  json groups = json::object();
  for (const auto& [name, group] : m.dim_groups()) {
    groups[name] = std::vector<int>(group.dims().begin(), group.dims().end());
  }
  return {{"name", m.model_name()},
          {"config", m.model_config()},
          {"version", m.model_version()},
          {"repository_version", m.version()},
          {"server_version", m.server_version()},
          {"horizon", m.horizon()},
          {"action_dim", m.action_dim()},
          {"real_action_dim", m.real_action_dim()},
          {"state_dim", m.state_dim()},
          {"default_num_steps", m.default_num_steps()},
          {"default_execute_steps", m.default_execute_steps()},
          {"dim_groups", groups}};
}

json AnsweredVersionsJson(const MethodSummary& summary) {
  json out = json::object();
  for (const auto& [version, queries] : summary.answered_versions) out[std::to_string(version)] = queries;
  return out;
}

}  // namespace

std::string_view TrajectoryDetailName(TrajectoryDetail detail) {
  switch (detail) {
    case TrajectoryDetail::kAll: return "all";
    case TrajectoryDetail::kMain: return "main";
    case TrajectoryDetail::kNone: return "none";
  }
  return "?";
}

json ParamsToJson(const MethodSpec& spec) {
  json params = json::object();
  if (spec.lambda) params["lambda"] = *spec.lambda;
  if (spec.window) params["window"] = *spec.window;
  if (!spec.dims.empty()) params["dims"] = spec.dims;
  if (spec.beta) params["beta"] = *spec.beta;
  if (!spec.schedule.empty()) params["schedule"] = spec.schedule;
  if (spec.num_candidates) params["n"] = *spec.num_candidates;
  if (spec.ensemble_k) params["k"] = *spec.ensemble_k;
  if (spec.paper) params["paper"] = true;
  if (spec.window_start) params["start"] = *spec.window_start;
  if (!spec.profile.empty()) params["profile"] = spec.profile;
  if (spec.taper) params["taper"] = *spec.taper;
  if (spec.late_steps) params["late"] = *spec.late_steps;
  if (spec.gate) params["gate"] = *spec.gate;
  return params;
}

json EffectiveToJson(const EffectiveParams& p) {
  switch (p.kind) {
    case MethodKind::kBaseline: return json::object();
    case MethodKind::kSeam:
      return {{"lambda", p.lambda},      {"window", p.window},   {"dims", p.dims},
              {"start", p.window_start}, {"profile", p.profile}, {"taper", p.taper},
              {"schedule", p.schedule},  {"late", p.late_steps}, {"gate", p.gate}};
    case MethodKind::kRtc:
    case MethodKind::kRtcNoJacobian: return {{"beta", p.beta}, {"schedule", p.schedule}};
    case MethodKind::kBid: return {{"n", p.num_candidates}, {"schedule", p.schedule}};
    case MethodKind::kActTe: return {{"k", p.ensemble_k}};
  }
  return json::object();
}

json MethodToJson(const PlannedMethod& method, const MethodSummary& summary) {
  json per_task = json::array();
  for (const TaskSummary& t : summary.per_task) {
    json row = {{"task", t.task},           {"label", "T" + std::to_string(t.task + 1)},
                {"name", TaskName(t.task)}, {"episodes", t.episodes},
                {"successes", t.successes}, {"success_pct", t.success_pct},
                {"failures", t.failures},   {"mean_steps", t.mean_steps}};
    row.update(SmoothnessFields(t.smoothness));
    per_task.push_back(std::move(row));
  }
  json out = {{"kind", std::string(MethodKindName(method.spec.kind))},
              {"server_method", std::string(ServerMethodName(method.spec.kind))},
              {"groups", method.groups},
              {"model_version", method.model_version},
              {"answered_versions", AnsweredVersionsJson(summary)},
              {"params", ParamsToJson(method.spec)},
              {"effective", EffectiveToJson(method.params)},
              {"episodes_per_task", method.episodes_per_task},
              {"episodes", summary.episodes},
              {"success_pct", summary.success_pct},
              {"failures", summary.failures},
              {"per_task", std::move(per_task)},
              {"timing", TimingToJson(summary.timing)}};
  out.update(SmoothnessFields(summary.smoothness));
  return out;
}

json EpisodeToJson(const EpisodeRecord& episode, const PlannedMethod& method, bool with_trajectory) {
  const EpisodeJob& job = episode.job;
  json out = {{"method", method.spec.key},
              {"task", job.task},
              {"label", "T" + std::to_string(job.task + 1)},
              {"episode", job.episode},
              {"sim_seed", job.seeds.sim_seed},
              {"chunk_seed", job.seeds.chunk_seed},
              {"outcome", sim::EpisodeStatusName(episode.outcome)},
              {"steps", episode.steps},
              {"wall_ms", episode.wall_ms}};
  if (!with_trajectory) return out;
  json actions = json::array();
  for (const sim::Action& a : episode.actions) {
    json row = json::array();
    for (float v : a) row.push_back(Round6(v));
    actions.push_back(std::move(row));
  }
  json positions = json::array();
  for (const auto& p : episode.positions) positions.push_back({Round6(p[0]), Round6(p[1])});
  json queries = json::array();
  for (const QueryRecord& q : episode.queries) {
    queries.push_back({{"step", q.request_step},
                       {"denoise_us", q.denoise_us},
                       {"guidance_us", q.guidance_us},
                       {"queue_us", q.queue_us},
                       {"prefix_us", q.prefix_us},
                       {"total_us", q.total_us},
                       {"num_steps", q.num_steps},
                       {"requested", std::string(GuidanceMethodLabel(q.requested))},
                       {"applied", std::string(GuidanceMethodLabel(q.applied))},
                       {"skipped_reason", q.skipped_reason},
                       {"inference_delay", q.inference_delay},
                       {"latency_ms", std::round(q.latency_ms * 1000.0) / 1000.0}});
  }
  out["actions"] = std::move(actions);
  out["positions"] = std::move(positions);
  out["queries"] = std::move(queries);
  return out;
}

json EvalToJson(const RunInfo& info, const EvalPlan& plan, const std::vector<MethodSummary>& summaries,
                const std::vector<EpisodeRecord>& episodes) {
  json tasks = json::array();
  const auto& suite = sim::TaskSuite();
  for (int index : info.task_indices) {
    if (index < 0 || static_cast<size_t>(index) >= suite.size()) continue;
    const sim::TaskSpec& t = suite[static_cast<size_t>(index)];
    const bool reach = t.kind == sim::TaskKind::kReach;
    json pillars = json::array();
    for (const sim::Circle& c : t.pillars) pillars.push_back({c.center.x, c.center.y, c.radius});
    json walls = json::array();
    for (const sim::Box& b : t.walls) walls.push_back({b.min.x, b.min.y, b.max.x, b.max.y});
    json task = {{"index", t.index},
                 {"label", "T" + std::to_string(t.index + 1)},
                 {"name", t.name},
                 {"prompt", t.prompt},
                 {"kind", reach ? "reach" : "pick_place"},
                 {"max_steps", t.max_steps},
                 {"num_routes", t.num_routes},
                 {"start", {t.start.x, t.start.y}},
                 {"goal", {t.goal.x, t.goal.y}},
                 {"goal_radius", reach ? sim::kReachRadius : sim::kPlaceRadius},
                 {"pillars", std::move(pillars)},
                 {"walls", std::move(walls)}};
    if (!reach) task["object"] = {t.object.x, t.object.y};
    tasks.push_back(std::move(task));
  }
  json ablations = json::array();
  for (Ablation a : info.ablations) ablations.push_back(std::string(AblationName(a)));
  json methods = json::object();
  for (size_t i = 0; i < plan.methods.size() && i < summaries.size(); ++i) {
    methods[plan.methods[i].spec.key] = MethodToJson(plan.methods[i], summaries[i]);
  }
  json episode_list = json::array();
  for (const EpisodeRecord& episode : episodes) {
    if (episode.job.method >= plan.methods.size()) continue;
    const PlannedMethod& method = plan.methods[episode.job.method];
    bool in_main = false;
    for (const std::string& group : method.groups) in_main = in_main || group == "main";
    const bool with_trajectory =
        info.trajectories == TrajectoryDetail::kAll || (info.trajectories == TrajectoryDetail::kMain && in_main);
    episode_list.push_back(EpisodeToJson(episode, method, with_trajectory));
  }
  const double episodes_total = static_cast<double>(episodes.size());
  json out = {{"tool", "seam-eval"},
              {"schema_version", 1},
              {"date", info.date},
              {"target", info.target},
              {"wall_s", info.wall_s},
              {"episodes_total", episodes.size()},
              {"episodes_per_s", info.wall_s > 0.0 ? episodes_total / info.wall_s : 0.0},
              {"model", MetadataToJson(info.metadata)}};
  if (!plan.version_metadata.empty()) {
    json models = json::object();
    for (int64_t version : info.model_versions) {
      const auto it = plan.version_metadata.find(version);
      if (it != plan.version_metadata.end()) models[std::to_string(version)] = MetadataToJson(it->second);
    }
    out["models"] = std::move(models);
  }
  out["machine"] = {{"cpu", info.machine.cpu_model}, {"hardware_threads", info.machine.hardware_threads}};
  out["settings"] = {{"seed", info.seed},
                     {"execute_steps", info.execute_steps},
                     {"num_steps", info.num_steps},
                     {"delay_steps", info.delay_steps},
                     {"camera", info.camera},
                     {"parallel", info.parallel},
                     {"episodes_per_task", info.episodes_per_task},
                     {"ablation_episodes_per_task", info.ablation_episodes_per_task},
                     {"ablations", ablations},
                     {"deadline_ms", info.deadline_ms ? json(*info.deadline_ms) : json(nullptr)},
                     {"trajectories", std::string(TrajectoryDetailName(info.trajectories))},
                     {"model_name", info.model.model_name},
                     {"model_version", info.model.model_version},
                     {"version_label", info.model.version_label},
                     {"model_versions", info.model_versions}};
  out["tasks"] = std::move(tasks);
  out["methods"] = std::move(methods);
  out["episodes"] = std::move(episode_list);
  return out;
}

}  // namespace seam::eval
