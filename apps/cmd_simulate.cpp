// drapelab simulate: static drape or implicit dynamics of a scene.json (docs/scene.md).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <unistd.h>

#include "apps/command.h"
#include "apps/scene_file.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/mesh_io.h"
#include "datasets/h5_store.h"
#include "sim/drape_coefficient.h"
#include "sim/dynamics.h"
#include "sim/scene.h"
#include "sim/static_solver.h"

namespace drapelab::apps {
namespace {

struct SimulateArgs {
  std::string scene_path, out_path, csv_path, ply_path, ply_frames_dir, linear_solver = "cholmod";
  std::string step = "inexact";
  int threads = 2;
  int repeats = 1;
  bool quiet = false;
};

void WriteMaterialAttributes(datasets::H5File& file, const std::string& group, const Material& m) {
  file.SetAttribute(group, "density_kg_m2", m.density_kg_m2);
  file.SetAttribute(group, "stretch_u_N_m", m.stretch_u_N_m);
  file.SetAttribute(group, "stretch_v_N_m", m.stretch_v_N_m);
  file.SetAttribute(group, "shear_N_m", m.shear_N_m);
  file.SetAttribute(group, "bend_u_Nm", m.bend_u_Nm);
  file.SetAttribute(group, "bend_v_Nm", m.bend_v_Nm);
}

// A Cusick test repeated on specimens whose starts differ by placement.imperfection_seed, as a
// drape test is repeated on several specimens: one row per specimen (seed, DC, nodes, energy J),
// the first the scene's own drape (`first`, its total energy `first_energy_J`), the DCs' mean
// and sample SD, and the report line.
struct CusickRepeats {
  Eigen::MatrixXd rows;
  double dc_mean = std::nan(""), dc_sd = std::nan("");
  std::string report;
};
CusickRepeats RepeatCusickTest(const sim::Scene& scene, const std::string& scene_path,
                               const sim::DrapeCoefficient& first, double first_energy_J, int n,
                               const sim::StaticSolverOptions& options, bool progress) {
  CusickRepeats out;
  out.rows.resize(n, 4);
  const unsigned seed0 = scene.placement.imperfection_seed;
  out.rows.row(0) << seed0, first.coefficient, first.nodes, first_energy_J;
  const sim::Obstacle& disk = *sim::TesterDisk(scene);
  for (int k = 1; k < n; ++k) {
    sim::Scene again = scene;
    again.placement.imperfection_seed = seed0 + k;
    const sim::DrapeResult r = sim::SolveDrape(again, options);
    if (!r.summary.IsSolutionUsable())
      throw FailureError(scene_path + ": repeat " + std::to_string(k + 1) + " (seed " +
                         std::to_string(seed0 + k) +
                         ") did not converge: " + r.summary.BriefReport());
    const sim::DrapeCoefficient dc = sim::CusickDrapeCoefficient(r.mesh, disk);
    out.rows.row(k) << seed0 + k, dc.coefficient, dc.nodes, r.summary.final_energy_J;
    if (progress)
      std::fprintf(stderr, "repeat %d/%d (seed %u): DC %.3f, %d nodes\n", k + 1, n, seed0 + k,
                   dc.coefficient, dc.nodes);
  }
  const Eigen::VectorXd dcs = out.rows.col(1);
  out.dc_mean = dcs.mean();
  out.dc_sd = std::sqrt((dcs.array() - out.dc_mean).square().sum() / (n - 1));
  std::map<int, int> nodes;
  for (int k = 0; k < n; ++k) ++nodes[static_cast<int>(out.rows(k, 2))];
  std::ostringstream s;
  s << "\nover " << n << " specimens (placement.imperfection_seed " << seed0 << "–" << seed0 + n - 1
    << "): DC " << std::fixed << std::setprecision(3) << out.dc_mean << " ± " << out.dc_sd
    << " (SD; " << dcs.minCoeff() << "–" << dcs.maxCoeff() << "); nodes";
  for (const auto& [count, times] : nodes) s << " " << count << " ×" << times;
  out.report = s.str();
  return out;
}

int RunSimulate(const SimulateArgs& a) {
  // Every output is checked before the solve (see RequireWritableOutput), and may not be the
  // scene or another output (RequireSeparateOutputs).
  RequireSeparateOutputs({{a.scene_path, "--scene"}},
                         {{a.out_path, "--out"}, {a.csv_path, "--csv"}, {a.ply_path, "--ply"}},
                         {{a.ply_frames_dir, "--ply-frames"}});
  RequireWritableOutput(a.out_path, "--out");
  if (!a.csv_path.empty()) RequireWritableOutput(a.csv_path, "--csv");
  if (!a.ply_path.empty()) RequireWritableOutput(a.ply_path, "--ply");
  if (!a.ply_frames_dir.empty()) RequireWritableFolder(a.ply_frames_dir, "--ply-frames");
  RequireReadableFile(a.scene_path, "--scene");
  const sim::Scene scene = sim::LoadScene(a.scene_path);
  const sim::DrapeProblem problem = CheckSceneFile(scene, a.scene_path);
  const bool progress = !a.quiet && isatty(STDERR_FILENO);
  const sim::LinearSolverType solver_type = sim::LinearSolverTypeFromString(a.linear_solver);
  DRAPELAB_CHECK_INPUT(a.threads >= 1, "--threads: must be ≥ 1");
  DRAPELAB_CHECK_INPUT(a.repeats >= 1, "--repeats: must be ≥ 1");
  if (a.repeats > 1) {
    DRAPELAB_CHECK_INPUT(scene.solve.mode == sim::SolveMode::kStatic && sim::TesterDisk(scene),
                         "--repeats: only for a static drape on a tester's disk (a Cusick test)");
    DRAPELAB_CHECK_INPUT(scene.placement.imperfection_m > 0,
                         a.scene_path << ": --repeats needs placement.imperfection_m > 0: without "
                                         "an imperfection every repeat is the same drape");
  }

  ClothMesh result = problem.mesh;
  std::vector<MatrixX3d> frames;
  std::vector<double> frame_times;
  std::string report;
  double final_energy_J = std::nan("");  // static: the drape's total energy
  sim::StaticSolverOptions static_options;
  static_options.linear_solver = solver_type;
  static_options.num_threads = a.threads;
  if (scene.solve.mode == sim::SolveMode::kStatic) {
    sim::StaticSolverOptions options = static_options;
    sim::DrapeResult r;
    {
      const NewtonProgressLine line(progress, "");
      options.progress = line.Callback();
      r = sim::SolveDrape(scene, options);
    }
    report = r.summary.BriefReport();
    if (!r.summary.IsSolutionUsable()) {
      throw FailureError(
          a.scene_path + ": static drape did not converge: " + report +
          " (tried Newton with line search; raise solve.max_iterations or check pins/obstacles)");
    }
    result = r.mesh;
    final_energy_J = r.summary.final_energy_J;
  } else {
    sim::DynamicsOptions options;
    options.time_step_s = scene.solve.dt_s;
    options.damping_mass_1_s = scene.solve.damping_mass_1_s;
    options.damping_stiffness_s = scene.solve.damping_stiffness_s;
    options.linear_solver = solver_type;
    options.num_threads = a.threads;
    options.inexact_step = a.step == "inexact";
    // Every stored frame is kept in memory until the end (and written to result.h5): refuse a
    // run that cannot hold them, before stepping (10⁸ steps with frame_every 1 would need TB).
    const double num_frames = 2.0 + scene.solve.steps / scene.solve.frame_every;
    const double frame_bytes = 3.0 * sizeof(double) * problem.mesh.num_vertices();
    // (Not checked where the system does not tell its memory.)
    const long pages = sysconf(_SC_PHYS_PAGES), page_bytes = sysconf(_SC_PAGE_SIZE);
    const double budget_bytes = 0.5 * static_cast<double>(pages) * static_cast<double>(page_bytes);
    DRAPELAB_CHECK_INPUT(pages <= 0 || page_bytes <= 0 || num_frames * frame_bytes <= budget_bytes,
                         a.scene_path
                             << ": solve: " << static_cast<long long>(num_frames) << " frames of "
                             << problem.mesh.num_vertices() << " vertices would need "
                             << num_frames * frame_bytes / (1 << 30)
                             << " GiB, over half of this machine's " << 2 * budget_bytes / (1 << 30)
                             << " GiB of memory; raise solve.frame_every or lower solve.steps");
    sim::ImplicitEulerIntegrator integrator(problem, options);
    frames.push_back(integrator.xyz());
    frame_times.push_back(0.0);
    sim::StepSummary last;
    long linear_iterations = 0, factorizations = 0;
    for (int step = 1; step <= scene.solve.steps; ++step) {
      last = integrator.Step();
      linear_iterations += last.linear_iterations;
      factorizations += last.numeric_factorizations;
      if (!integrator.xyz().allFinite()) {
        throw FailureError(a.scene_path + ": dynamics blew up at step " + std::to_string(step) +
                           " (non-finite positions); reduce solve.dt_s or raise damping");
      }
      if (step % scene.solve.frame_every == 0 || step == scene.solve.steps) {
        frames.push_back(integrator.xyz());
        frame_times.push_back(integrator.time_s());
      }
      if (progress) {
        std::fprintf(stderr, "\rstep %d/%d  t = %.3f s  kinetic %.3g J  (%.0f ms/step)", step,
                     scene.solve.steps, integrator.time_s(), last.kinetic_energy_J,
                     1e3 * last.wall_time_s);
      }
    }
    if (progress) std::fprintf(stderr, "\n");
    std::ostringstream s;
    s << "implicit Euler (" << a.step << " step): " << scene.solve.steps << " steps of "
      << scene.solve.dt_s << " s, " << factorizations << " CHOLMOD factorizations, "
      << linear_iterations << " PCG iterations, final kinetic energy " << last.kinetic_energy_J
      << " J, potential " << last.potential_energy_J << " J";
    report = s.str();
    result.xyz = integrator.xyz();
  }

  // On a drape tester (one disk among the obstacles) the Cusick drape coefficient of the result.
  std::optional<sim::DrapeCoefficient> drape;
  if (const sim::Obstacle* disk = sim::TesterDisk(scene)) {
    std::ostringstream s;
    try {
      drape = sim::CusickDrapeCoefficient(result, *disk);  // the final state in either mode
      s << "\nCusick drape coefficient " << std::fixed << std::setprecision(3) << drape->coefficient
        << " (" << std::setprecision(1) << 100 * drape->coefficient << " %): shadow "
        << std::setprecision(4) << drape->shadow_area_m2 << " m², specimen "
        << drape->specimen_area_m2 << " m², disk " << drape->disk_area_m2 << " m²; " << drape->nodes
        << (drape->nodes == 1 ? " node" : " nodes");
    } catch (const InputError& e) {
      // Not a drape test (a specimen no larger than the disk): the drape itself stands.
      s << "\nno Cusick drape coefficient: " << e.what();
    }
    report += s.str();
  }
  // --repeats: the same test on specimens whose starts differ by their imperfection's seed.
  CusickRepeats repeats;
  if (a.repeats > 1) {
    if (drape) {
      repeats = RepeatCusickTest(scene, a.scene_path, *drape, final_energy_J, a.repeats,
                                 static_options, progress);
      report += repeats.report;
    } else {
      report += "\nno repeats: the drape has no Cusick drape coefficient";
    }
  }

  auto file = datasets::H5File::Create(a.out_path);
  datasets::WriteMesh(file, result);
  if (drape) {
    file.SetAttribute("/", "cusick_drape_coefficient", drape->coefficient);
    file.SetAttribute("/", "cusick_shadow_area_m2", drape->shadow_area_m2);
    file.SetAttribute("/", "cusick_specimen_area_m2", drape->specimen_area_m2);
    file.SetAttribute("/", "cusick_disk_area_m2", drape->disk_area_m2);
    file.SetAttribute("/", "cusick_nodes", static_cast<int64_t>(drape->nodes));
  }
  if (repeats.rows.rows() > 0) {
    file.WriteMatrix("/cusick_repeats", datasets::MatrixXdRow(repeats.rows), "seed, DC, nodes, J");
    file.SetAttribute("/cusick_repeats", "columns", std::string("seed,dc,nodes,energy_J"));
    file.SetAttribute("/cusick_repeats", "dc_mean", repeats.dc_mean);
    file.SetAttribute("/cusick_repeats", "dc_sd", repeats.dc_sd);
  }
  file.SetAttribute("/mesh", "frame", std::string("world (scene placement)"));
  file.SetAttribute("/", "scene_json", sim::SceneToJson(scene));
  file.SetAttribute("/", "solve_mode", sim::ToString(scene.solve.mode));
  file.SetAttribute("/", "solver_report", report);
  WriteMaterialAttributes(file, "/", scene.material);
  for (size_t k = 0; k < frames.size(); ++k) {
    const std::string path = "/frames/" + std::to_string(k) + "/xyz";
    file.WriteMatrix(path, datasets::MatrixXdRow(frames[k]), "m");
    file.SetAttribute("/frames/" + std::to_string(k), "time_s", frame_times[k]);
  }
  file.Commit();
  if (!a.csv_path.empty()) WriteVerticesCsv(a.csv_path, result);
  if (!a.ply_path.empty()) WritePly(a.ply_path, result);
  if (!a.ply_frames_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(a.ply_frames_dir, ec);
    DRAPELAB_CHECK_INPUT(std::filesystem::is_directory(a.ply_frames_dir),
                         a.ply_frames_dir << ": --ply-frames cannot be created: " << ec.message());
    for (size_t k = 0; k < frames.size(); ++k) {
      ClothMesh frame = result;
      frame.xyz = frames[k];
      char name[32];
      std::snprintf(name, sizeof(name), "frame_%05zu.ply", k);
      WritePly(std::filesystem::path(a.ply_frames_dir) / name, frame);
    }
  }
  if (!a.quiet) std::cout << report << "\nwrote " << a.out_path << "\n";
  return 0;
}

}  // namespace

void RegisterSimulate(CLI::App& app, Action& action) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* sub = app.add_subcommand(
      "simulate",
      "Static drape (Newton) or implicit-Euler dynamics of a scene.json (docs/scene.md)");
  sub->add_option("--scene", args->scene_path, "scene.json")->required();
  sub->add_option("--out", args->out_path,
                  "result.h5: /mesh (final state) and, for dynamics, /frames/<k>/xyz")
      ->required();
  sub->add_option("--csv", args->csv_path,
                  "also write the final vertices as CSV (u_m,v_m,x_m,y_m,z_m)");
  sub->add_option("--ply", args->ply_path, "also write the final mesh as PLY");
  sub->add_option("--ply-frames", args->ply_frames_dir,
                  "dynamics: also write every frame as DIR/frame_NNNNN.ply");
  sub->add_option("--linear-solver", args->linear_solver, "cholmod | eigen_ldlt | pcg")
      ->capture_default_str();
  sub->add_option("--step", args->step,
                  "dynamics with --linear-solver cholmod: inexact (multigrid PCG to 1/10 of "
                  "backward Euler's local error, CHOLMOD where it does not get there; "
                  "docs/scene.md) | exact (a CHOLMOD solve every step)")
      ->check(CLI::IsMember({"inexact", "exact"}))
      ->capture_default_str();
  sub->add_option("--threads", args->threads,
                  "assembly threads: 1 serial; 2 or more split the energy assembly of meshes of "
                  "2000 triangles or more in two halves on two threads")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  sub->add_option("--repeats", args->repeats,
                  "Cusick test: also drape N−1 more specimens whose starts differ by "
                  "placement.imperfection_seed, and report the DC's mean, SD and the nodes "
                  "(result.h5 /cusick_repeats: seed, DC, nodes, energy J per row; attributes "
                  "dc_mean, dc_sd)")
      ->check(CLI::Range(1, 1000));
  sub->add_flag("--quiet", args->quiet, "no progress or report");
  sub->callback([args, &action] { action = [args]() -> int { return RunSimulate(*args); }; });
}

}  // namespace drapelab::apps
