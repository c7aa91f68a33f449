// ViSP's tutorial-ibvs-4pts as a peer of partial-servo's IBVS diagram (docs/IBVS.md).
//
// The tutorial's loop (vpServo EYEINHAND_CAMERA with vpFeaturePoint, vpSimulatorCamera at
// 0.040 s, lam = 0.5), run until |e| < eps or max_steps velocity commands, printing one JSON
// object: the number of commands applied before |e| < eps (the index of the first step under
// the tolerance), the first velocity, the final error and the time per iteration. Built only on
// request (bench/peers/build.sh), never by the test suite.
//
//   ibvs_4pts_visp [--interaction current|desired|mean] [--points 4|2] [--saturate]
//                  [--adaptive L0,LINF,SLOPE] [--max-velocity V,W] [--continuous MU]
//                  [--eps 1e-4] [--max-steps 2000] [--repeats 1] [--trajectory FILE]
//
// --adaptive sets vpAdaptiveGain(L0, LINF, SLOPE) in place of lam = 0.5 (ViSP's
// tutorial-ibvs-4pts's adaptive variant: 4, 0.4, 30). --max-velocity sets the simulator's
// limits [m/s, rad/s] (vpRobot::saturateVelocities scales the whole command down) and records
// the saturated command. --continuous MU runs vpServo::computeControlLaw(t) with t = iter dt
// and vpServo::setMu(MU) (ViSP's continuous sequencing: e = -lambda (e1 - e1(0) exp(-mu t))).
//
// --points 2 keeps the first two points (the partial-information variant); --saturate keeps
// vpSimulatorCamera's default velocity limits (vpRobot::saturateVelocities scales the whole
// command down when one component exceeds its limit), which partial-servo does not model:
// without it the limits are raised out of reach. The limits used are printed. --trajectory writes step, |e| and the commanded velocity (%.17g).

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpMath.h>
#include <visp3/core/vpPoint.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/robot/vpRobot.h>
#include <visp3/vs/vpAdaptiveGain.h>
#include <visp3/vs/vpServo.h>

namespace {

struct Options {
  std::string interaction = "current";
  unsigned int points = 4;
  bool saturate = false;
  double eps = 1e-4;
  unsigned int max_steps = 2000;
  unsigned int repeats = 1;
  std::string trajectory;
  bool adaptive = false;
  double gain_at_zero = 0.0, gain_at_infinity = 0.0, slope_at_zero = 0.0;
  double max_linear = 0.0, max_angular = 0.0;  // 0: not set
  double mu = -1.0;                             // < 0: not continuous
};

struct Result {
  unsigned int steps = 0;
  bool converged = false;
  vpColVector first_velocity;
  double final_error_norm = 0.0;
  vpHomogeneousMatrix cMo;
  double max_translation_velocity = 0.0;
  double max_rotation_velocity = 0.0;
};

void usage_error(const char *message) {
  std::fprintf(stderr, "ibvs_4pts_visp: %s\n", message);
  std::exit(2);
}

Options parse(int argc, char **argv) {
  Options options;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage_error(("missing value after " + arg).c_str());
      return argv[++i];
    };
    if (arg == "--interaction") options.interaction = value();
    else if (arg == "--points") options.points = static_cast<unsigned int>(std::atoi(value().c_str()));
    else if (arg == "--saturate") options.saturate = true;
    else if (arg == "--eps") options.eps = std::atof(value().c_str());
    else if (arg == "--max-steps") options.max_steps = static_cast<unsigned int>(std::atoi(value().c_str()));
    else if (arg == "--repeats") options.repeats = static_cast<unsigned int>(std::atoi(value().c_str()));
    else if (arg == "--trajectory") options.trajectory = value();
    else if (arg == "--adaptive") {
      options.adaptive = true;
      if (std::sscanf(value().c_str(), "%lf,%lf,%lf", &options.gain_at_zero, &options.gain_at_infinity,
                      &options.slope_at_zero) != 3)
        usage_error("--adaptive takes L0,LINF,SLOPE");
    }
    else if (arg == "--max-velocity") {
      if (std::sscanf(value().c_str(), "%lf,%lf", &options.max_linear, &options.max_angular) != 2)
        usage_error("--max-velocity takes V,W");
    }
    else if (arg == "--continuous") options.mu = std::atof(value().c_str());
    else usage_error(("unknown option " + arg).c_str());
  }
  if (options.interaction != "current" && options.interaction != "desired" && options.interaction != "mean")
    usage_error("--interaction must be current, desired or mean");
  if (options.points != 4 && options.points != 2) usage_error("--points must be 4 or 2");
  if (options.repeats < 1) usage_error("--repeats must be at least 1");
  return options;
}

Result servo(const Options &options, FILE *trajectory) {
  vpHomogeneousMatrix cdMo(0, 0, 0.75, 0, 0, 0);
  vpHomogeneousMatrix cMo(0.15, -0.1, 1., vpMath::rad(10), vpMath::rad(-10), vpMath::rad(50));

  std::vector<vpPoint> point(4);
  point[0].setWorldCoordinates(-0.1, -0.1, 0);
  point[1].setWorldCoordinates(0.1, -0.1, 0);
  point[2].setWorldCoordinates(0.1, 0.1, 0);
  point[3].setWorldCoordinates(-0.1, 0.1, 0);
  point.resize(options.points);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  if (options.interaction == "current") task.setInteractionMatrixType(vpServo::CURRENT);
  else if (options.interaction == "desired") task.setInteractionMatrixType(vpServo::DESIRED);
  else task.setInteractionMatrixType(vpServo::MEAN);
  if (options.adaptive) {
    vpAdaptiveGain lambda(options.gain_at_zero, options.gain_at_infinity, options.slope_at_zero);
    task.setLambda(lambda);
  }
  else
    task.setLambda(0.5);
  if (options.mu >= 0.0) task.setMu(options.mu);

  std::vector<vpFeaturePoint> p(options.points), pd(options.points);
  for (unsigned int i = 0; i < options.points; i++) {
    point[i].track(cdMo);
    vpFeatureBuilder::create(pd[i], point[i]);
    point[i].track(cMo);
    vpFeatureBuilder::create(p[i], point[i]);
    task.addFeature(p[i], pd[i]);
  }

  vpHomogeneousMatrix wMc, wMo;
  vpSimulatorCamera robot;
  robot.setSamplingTime(0.040);
  if (options.max_linear > 0.0) {
    robot.setMaxTranslationVelocity(options.max_linear);
    robot.setMaxRotationVelocity(options.max_angular);
  }
  else if (!options.saturate) {
    robot.setMaxTranslationVelocity(1e6);
    robot.setMaxRotationVelocity(1e6);
  }
  vpColVector v_max(6);
  for (unsigned int k = 0; k < 3; k++) {
    v_max[k] = robot.getMaxTranslationVelocity();
    v_max[k + 3] = robot.getMaxRotationVelocity();
  }
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  Result result;
  result.max_translation_velocity = robot.getMaxTranslationVelocity();
  result.max_rotation_velocity = robot.getMaxRotationVelocity();
  for (unsigned int iter = 0; iter <= options.max_steps; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    for (unsigned int i = 0; i < options.points; i++) {
      point[i].track(cMo);
      vpFeatureBuilder::create(p[i], point[i]);
    }
    vpColVector v = options.mu >= 0.0 ? task.computeControlLaw(iter * robot.getSamplingTime()) : task.computeControlLaw();
    // The command the simulator executes (vpSimulatorCamera::setVelocity saturates it so).
    if (options.max_linear > 0.0) v = vpRobot::saturateVelocities(v, v_max);
    double error_norm = std::sqrt(task.getError().sumSquare());
    if (iter == 0) result.first_velocity = v;
    if (trajectory) {
      std::fprintf(trajectory, "%u,%.17g", iter, error_norm);
      for (unsigned int k = 0; k < 6; k++) std::fprintf(trajectory, ",%.17g", v[k]);
      std::fprintf(trajectory, "\n");
    }
    result.steps = iter;
    result.final_error_norm = error_norm;
    result.cMo = cMo;
    if (error_norm < options.eps) {
      result.converged = true;
      break;
    }
    if (iter < options.max_steps) robot.setVelocity(vpRobot::CAMERA_FRAME, v);
  }
  task.kill();
  return result;
}

}  // namespace

int main(int argc, char **argv) {
  Options options = parse(argc, argv);
  FILE *trajectory = nullptr;
  if (!options.trajectory.empty()) {
    trajectory = std::fopen(options.trajectory.c_str(), "w");
    if (!trajectory) usage_error(("cannot write " + options.trajectory).c_str());
    std::fprintf(trajectory, "step,err_norm,vx,vy,vz,wx,wy,wz\n");
  }
  Result result;
  double best = 1e300;
  try {
    for (unsigned int r = 0; r < options.repeats; r++) {
      auto start = std::chrono::steady_clock::now();
      result = servo(options, r == 0 ? trajectory : nullptr);
      double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (elapsed < best) best = elapsed;
    }
  } catch (const vpException &e) {
    std::fprintf(stderr, "ibvs_4pts_visp: ViSP exception: %s\n", e.getMessage());
    return 1;
  }
  if (trajectory) std::fclose(trajectory);

  vpHomogeneousMatrix cdMo(0, 0, 0.75, 0, 0, 0);
  vpHomogeneousMatrix cdMc = cdMo * result.cMo.inverse();
  vpThetaUVector tu(cdMc.getRotationMatrix());
  vpTranslationVector t = cdMc.getTranslationVector();
  std::printf("{\"visp_version\": \"%d.%d.%d\", \"interaction\": \"%s\", \"points\": %u, \"saturate\": %s, ",
              VISP_VERSION_MAJOR, VISP_VERSION_MINOR, VISP_VERSION_PATCH, options.interaction.c_str(), options.points, options.saturate ? "true" : "false");
  std::printf("\"steps\": %u, \"converged\": %s, \"final_error_norm\": %.17g, ", result.steps,
              result.converged ? "true" : "false", result.final_error_norm);
  std::printf("\"first_velocity\": [");
  for (unsigned int k = 0; k < 6; k++) std::printf("%s%.17g", k ? ", " : "", result.first_velocity[k]);
  std::printf("], \"final_translation_error_m\": %.17g, \"final_rotation_error_rad\": %.17g, ",
              std::sqrt(t.sumSquare()), std::sqrt(tu.sumSquare()));
  std::printf("\"max_translation_velocity\": %.17g, \"max_rotation_velocity\": %.17g, ",
              result.max_translation_velocity, result.max_rotation_velocity);
  std::printf("\"seconds_per_iteration\": %.6g}\n", best / (result.steps + 1));
  return 0;
}
