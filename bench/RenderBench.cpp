// Ray casting: accuracy costs time, beside VTK's volume mappers in the same
// run and on the same volume and camera; and heart visibility of the
// paper's designs on the phantoms with static distractors, on our motion
// and on the phantom's exact motion of its tissue.
//   render_bench [--quick] [--out DIR] [--only timing|visibility|speed] [--steps S...] [--rounds N]   (under xvfb-run: VTK needs GL)
#include "FramePipeline.h"
#include "HeartModel.h"
#include "MotionEstimation.h"
#include "OpenCLContext.h"
#include "RayCasterOpenCL.h"
#include "PhantomSimulator.h"
#include "Scene.h"
#include "VtkPeer.h"

#include "BenchImages.h"

#include <CLI/CLI.hpp>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

using namespace motiontf;
using namespace motiontf::render;
using Clock = std::chrono::steady_clock;

namespace {

using bench::toImage;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// A phantom through the frame pipeline: its motion computed by our flow, its labels for the visibility share.
struct Study {
  std::shared_ptr<const phantom::PhantomResult> ph;
  std::shared_ptr<StudyInputs> inputs;
};

// The phantom's image with `motion`, its labels for the share.
std::shared_ptr<StudyInputs> inputsFor(const std::shared_ptr<const phantom::PhantomResult>& ph, std::shared_ptr<const MotionField4D> motion) {
  auto inputs = std::make_shared<StudyInputs>(ph->image, ph);
  inputs->setMotion(std::move(motion));
  inputs->setLabels([ph](std::size_t t) { return ph->labelsOf(t); }, phantom::Myocardium);
  return inputs;
}

Study makeStudy(const std::string& scene) {
  Study s;
  s.ph = std::make_shared<const phantom::PhantomResult>(phantom::simulatePhantom(phantom::loadScene(scene)));
  auto motion = std::make_shared<const flow::MotionResult>(flow::estimateMotion(s.ph->image, flow::FlowParams{}));
  s.inputs = inputsFor(s.ph, std::shared_ptr<const MotionField4D>(motion, &motion->field));
  return s;
}

} // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string only;  // "timing", "speed" or "visibility"; empty: timing and visibility
  std::filesystem::path out = "docs/render";
  CLI::App cli{"Our ray caster beside VTK's mappers, and the heart's share of the paper's designs (run under xvfb-run)"};
  cli.add_flag("--quick", quick, "fewer rounds");
  cli.add_option("--out", out, "where the CSVs and images go")->capture_default_str();
  cli.add_option("--only", only, "one part only")->check(CLI::IsMember({"timing", "speed", "visibility"}));
  std::vector<double> speedSteps = {0.25, 0.5, 1.0, 1.5, 2.0};
  int speedRounds = 0;
  cli.add_option("--steps", speedSteps, "the steps of the speed part (x min spacing)")->capture_default_str();
  cli.add_option("--rounds", speedRounds, "rounds per step of the speed part (default 21, 7 with --quick)")->check(CLI::PositiveNumber);
  CLI11_PARSE(cli, argc, argv);
  std::filesystem::create_directories(out);
  if (!ocl::Context::shared()) {
    std::printf("no OpenCL device: %s\n", ocl::Context::unavailableReason().c_str());
    return 1;
  }
  std::printf("OpenCL: %s (%s)\n", ocl::Context::shared()->info().name.c_str(), ocl::Context::shared()->info().version.c_str());
  const int repeats = quick ? 3 : 7;

  // ---- Part 1: ms per frame vs PSNR against a fine-step rendering.
  if (only.empty() || only == "timing") {
    Study st = makeStudy("distractors");
    const auto& g = st.ph->image.geometry();
    const std::size_t phase = 4;
    const FrameVolumes fv = st.inputs->volumes(phase, kAllAttributes);  // what the pipeline casts, for VTK's mappers
    const RenderInputs in = fv.inputs();
    if (in.grid.direction != std::array<double, 9>{1, 0, 0, 0, 1, 0, 0, 0, 1}) throw std::logic_error("the phantom's axes are the world's, as VTK renders it");
    FramePipeline pipeline(st.inputs, Backend::OpenCL);
    const tf::TfDesign intensity = tf::preset("fig3a-intensity"), motionDesign = tf::preset("fig8c-motion-times-intensity");
    std::ofstream csv(out / "render_timing.csv");
    csv << "size,renderer,design,classification,step_fraction,ms_per_frame,psnr_db\n";
    std::printf("\n## Ray casting: ms per frame vs PSNR (distractors phantom %zux%zux%zu, phase %zu, pose 30/25)\n\n", g.size[0], g.size[1], g.size[2], phase);
    std::printf("| size | renderer | design | classification | step (x min spacing) | ms/frame (median of %d) | PSNR vs fine step (dB) |\n|---|---|---|---|---|---|---|\n", repeats);
    const double minSpacing = std::min({g.spacingMm[0], g.spacingMm[1], g.spacingMm[2]});
    for (int size : {256, 512}) {
      test::VtkVolumeRenderer fp(in.grid, fv.attributes[0], intensity, test::VtkMapper::FixedPoint, 0.5 * minSpacing, size, size);
      const Camera cam = fp.setOrbit(30, 25);
      // The fine-step references: our OpenCL caster at 1/20 of the smallest
      // spacing (it matches the double reference to >= 45 dB, tests).
      RenderSettings fine;
      fine.stepFraction = 0.05;
      const auto fineI = pipeline.raycast({intensity, cam, fine}, phase), fineM = pipeline.raycast({motionDesign, cam, fine}, phase);
      if (size == 512) {
        cv::imwrite((out / "timing-fine-intensity.png").string(), toImage(fineI.colour, size, size));
        cv::imwrite((out / "timing-fine-mu-times-I.png").string(), toImage(fineM.colour, size, size));
      }
      auto row = [&](const std::string& renderer, const std::string& design, const std::string& cls, double stepF, double ms, double psnr) {
        std::printf("| %d² | %s | %s | %s | %.2f | %.1f | %.1f |\n", size, renderer.c_str(), design.c_str(), cls.c_str(), stepF, ms, psnr);
        std::fflush(stdout);
        csv << size << "," << renderer << "," << design << "," << cls << "," << stepF << "," << ms << "," << psnr << "\n";
      };
      test::VtkVolumeRenderer gpu(in.grid, fv.attributes[0], intensity, test::VtkMapper::Gpu, 0.5 * minSpacing, size, size);
      (void)gpu.setOrbit(30, 25);
      for (auto mapper : {test::VtkMapper::FixedPoint, test::VtkMapper::Gpu})
        for (double stepF : {0.25, 0.5, 1.0, 1.5, 2.0}) {
          test::VtkVolumeRenderer& vtk = mapper == test::VtkMapper::FixedPoint ? fp : gpu;
          vtk.setSampleDistance(stepF * minSpacing);
          std::vector<double> ms;
          std::vector<float> img;
          for (int r = 0; r < repeats + 1; ++r) {
            img = vtk.render();
            if (r) ms.push_back(vtk.lastRenderMs());  // the first render builds the mapper's tables
          }
          row(mapper == test::VtkMapper::FixedPoint ? "vtkFixedPointVolumeRayCastMapper" : "vtkGPUVolumeRayCastMapper (Mesa llvmpipe)", "I", "post", stepF,
              median(ms), psnrRgb(img, fineI.colour));
        }
      for (const auto* d : {&intensity, &motionDesign})
        for (auto cls : {Classification::Post, Classification::Pre})
          for (double stepF : {0.25, 0.5, 1.0, 1.5, 2.0}) {
            RenderSettings s;
            s.stepFraction = stepF;
            s.classification = cls;
            FrameBuffers fb;
            std::vector<double> ms;
            for (int r = 0; r < repeats + 1; ++r) {  // the first uploads the volumes
              const auto t0 = Clock::now();
              fb = pipeline.raycast({*d, cam, s}, phase);
              if (r) ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
            }
            row("motiontf OpenCL (colour + motion buffers)", d->opacity.text(), cls == Classification::Post ? "post" : "pre", stepF, median(ms),
                psnrRgb(fb.colour, d == &intensity ? fineI.colour : fineM.colour));
          }
    }
  }

  // ---- The intensity design beside VTK's fixed-point mapper, interleaved
  // frame by frame (the same load on both), 512², ratios first.
  if (only == "speed") {
    Study st = makeStudy("distractors");
    const auto& g = st.ph->image.geometry();
    const std::size_t phase = 4;
    const FrameVolumes fv = st.inputs->volumes(phase, kAllAttributes);
    const RenderInputs in = fv.inputs();
    FramePipeline pipeline(st.inputs, Backend::OpenCL);
    const tf::TfDesign intensity = tf::preset("fig3a-intensity");
    const double minSpacing = std::min({g.spacingMm[0], g.spacingMm[1], g.spacingMm[2]});
    const int size = 512, rounds = speedRounds > 0 ? speedRounds : quick ? 7 : 21;
    test::VtkVolumeRenderer fp(in.grid, fv.attributes[0], intensity, test::VtkMapper::FixedPoint, 0.5 * minSpacing, size, size);
    // "ours" is the pipeline's frame (colour and motion buffers); "colour
    // only" the same caster without the displacement, the job VTK's mapper does.
    RenderInputs colourOnly = in;
    colourOnly.displacementMm = {};
    colourOnly.labels = {};
    OpenCLRayCaster plain;
    // Two poses: oblique, and down the slice axis (the viewer's opening
    // view: every ray crosses the stack, many samples per cell).
    for (auto [az, el] : {std::pair{30.0, 25.0}, std::pair{0.0, 90.0}}) {
      const Camera cam = fp.setOrbit(az, el);
      RenderSettings fine;
      fine.stepFraction = 0.05;
      const auto fineI = pipeline.raycast({intensity, cam, fine}, phase);
      std::printf("\n## The intensity design at 512², pose %.0f/%.0f, interleaved with vtkFixedPointVolumeRayCastMapper (median of %d)\n\n", az, el, rounds);
      std::printf("| step (x min spacing) | ours ms | VTK ms | ours / VTK | colour only ms | colour only / VTK | ours PSNR (dB) | VTK PSNR (dB) |\n"
                  "|---|---|---|---|---|---|---|---|\n");
      for (double stepF : speedSteps) {
        fp.setSampleDistance(stepF * minSpacing);
        RenderSettings s;
        s.stepFraction = stepF;
        plain.setInputs(intensity, colourOnly, s);
        std::vector<double> ours, vtk, colourMs;
        std::vector<float> vimg;
        FrameBuffers fb, fc;
        for (int r = 0; r < rounds + 1; ++r) {
          vimg = fp.render();
          if (r) vtk.push_back(fp.lastRenderMs());
          auto t0 = Clock::now();
          fb = pipeline.raycast({intensity, cam, s}, phase);
          if (r) ours.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
          t0 = Clock::now();
          fc = plain.render(cam);
          if (r) colourMs.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        }
        if (psnrRgb(fc.colour, fb.colour) < 99) throw std::logic_error("the colour-only frame differs from the pipeline's");
        std::printf("| %.2f | %.1f | %.1f | %.2f | %.1f | %.2f | %.1f | %.1f |\n", stepF, median(ours), median(vtk), median(ours) / median(vtk), median(colourMs),
                    median(colourMs) / median(vtk), psnrRgb(fb.colour, fineI.colour), psnrRgb(vimg, fineI.colour));
        std::fflush(stdout);
      }
    }
    const Camera cam = fp.setOrbit(30, 25);
    // The interpreter (a design whose kernel is not built yet, in the
    // viewer) against the design's own kernel, the same design and frame.
    std::printf("\n## The interpreter against the design's own kernel, 512², step 0.5 (median of 5 each)\n\n");
    std::printf("| design | interpreter ms | own kernel ms | interpreter / kernel | PSNR between them (dB) |\n|---|---|---|---|---|\n");
    for (const char* preset : {"fig3a-intensity", "fig8c-motion-times-intensity"}) {
      tf::TfDesign d = tf::preset(preset);
      d.opacity = tf::Expression::parse(d.opacity.text() + " + 0");  // a text no run of this process has built
      OpenCLRayCaster rc;
      rc.setInterpretWhileBuilding(true);
      rc.setInputs(d, in, RenderSettings{});
      auto timeFrames = [&](FrameBuffers& last) {
        std::vector<double> ms;
        for (int r = 0; r < 6; ++r) {
          const auto t0 = Clock::now();
          last = rc.render(cam);
          if (r) ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        }
        return median(ms);
      };
      FrameBuffers a, b;
      const bool interpreted = rc.interpreting();
      const double tInterp = timeFrames(a);  // six frames: within the 400 ms before its kernel is built
      for (int k = 0; k < 600 && rc.interpreting(); ++k) {
        (void)rc.render(cam);
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      const double tOwn = timeFrames(b);
      std::printf("| `%s` (%s) | %.1f | %.1f | %.2f | %.1f |\n", d.opacity.text().c_str(), interpreted ? "interpreted" : "NOT interpreted", tInterp, tOwn,
                  tInterp / tOwn, psnrRgb(a.colour, b.colour));
      std::fflush(stdout);
    }
  }

  // ---- Part 2: heart visibility: the share of composited opacity from myocardium.
  if (only.empty() || only == "visibility") {
    std::ofstream csv(out / "heart_visibility.csv");
    csv << "scene,design,opacity,pose_azimuth,pose_elevation,myocardium_share,blood_pool_share,static_tissue_share,background_share\n";
    std::printf("\n## Heart visibility: share of composited opacity by the label of the voxel it came from\n\n");
    std::printf("| scene | design (preset) | opacity | myocardium, pose 0/20 | pose 90/20 | pose 200/-20 | myocardium mean | blood pool mean | static tissue mean | background mean |\n"
                "|---|---|---|---|---|---|---|---|---|---|\n");
    const std::vector<std::string> presets = {"fig3a-intensity", "fig3b-intensity-gradient", "fig3c-motion", "fig8c-motion-times-intensity", "fig11-motion-gradient",
                                              "evidence-times-intensity"};
    const std::vector<std::pair<double, double>> poses = {{0.0, 20.0}, {90.0, 20.0}, {200.0, -20.0}};
    for (const std::string scene : {"distractors", "strain-intensity"}) {
      Study st = makeStudy(scene);
      const std::size_t phase = 4;
      FramePipeline pipeline(st.inputs, Backend::OpenCL);
      // The same scene on the phantom's own motion of its tissue (zero in the
      // background, which the phantom's map also moves; no evidence: every
      // voxel counts fully): what the motion designs give when the motion is exact.
      auto truthField = std::make_shared<MotionField4D>(st.ph->displacement);
      for (std::size_t t = 0; t < truthField->geometry.size[3]; ++t) {
        const std::uint8_t* labels = st.ph->labelsOf(t);
        float* u = truthField->phase(t);
        for (std::size_t i = 0; i < truthField->geometry.voxelsPerPhase(); ++i)
          if (labels[i] == phantom::Background) u[3 * i] = u[3 * i + 1] = u[3 * i + 2] = 0;
      }
      auto truthInputs = inputsFor(st.ph, truthField);
      FramePipeline truthPipeline(truthInputs, Backend::OpenCL);
      std::vector<cv::Mat> tiles;
      // Each preset on our motion; then those that read mu or gmu on the
      // exact one (which carries no evidence: ev is 1 there).
      struct Run {
        std::string name, label;
        StudyInputs* inputs;
        FramePipeline* pipe;
      };
      std::vector<Run> runs;
      for (const auto& name : presets) runs.push_back({name, name, st.inputs.get(), &pipeline});
      for (const auto& name : presets)
        if (tf::preset(name).attributes() & (tf::UsesMu | tf::UsesGMu)) runs.push_back({name, name + " (true motion)", truthInputs.get(), &truthPipeline});
      for (const Run& r : runs) {
        const std::string& name = r.name;
        const std::string& run = r.label;
        const bool ours = r.pipe == &pipeline;
        const tf::TfDesign d = tf::preset(name);
        StudyInputs& inputs = *r.inputs;
        FramePipeline& pipe = *r.pipe;
        RenderSettings s;
        // share[label][pose]
        double share[4][3] = {};
        for (std::uint8_t label : {phantom::Background, phantom::StaticTissue, phantom::Myocardium, phantom::BloodPool}) {
          inputs.setHeartLabel(label);
          for (std::size_t k = 0; k < poses.size(); ++k) {
            const Camera cam = orbitCamera(inputs.grid(), 384, 384, poses[k].first, poses[k].second);
            const FrameBuffers fb = pipe.raycast({d, cam, s}, phase);
            double total = 0, part = 0;
            for (std::size_t i = 0; i < fb.opacity.size(); ++i) total += fb.opacity[i], part += fb.labelOpacity[i];
            share[label][k] = total > 0 ? part / total : 0;
            if (label == phantom::Myocardium && k == 0 && ours) {
              cv::Mat img = toImage(fb.colour, fb.width, fb.height);
              cv::putText(img, d.opacity.text(), {8, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.7, {255, 255, 255}, 2);
              cv::imwrite((out / ("visibility-" + scene + "-" + name + ".png")).string(), img);
              tiles.push_back(img);
            }
          }
        }
        auto mean = [&](int l) { return (share[l][0] + share[l][1] + share[l][2]) / 3; };
        for (std::size_t k = 0; k < poses.size(); ++k)
          csv << scene << "," << run << "," << d.opacity.text() << "," << poses[k].first << "," << poses[k].second << "," << share[phantom::Myocardium][k] << ","
              << share[phantom::BloodPool][k] << "," << share[phantom::StaticTissue][k] << "," << share[phantom::Background][k] << "\n";
        std::printf("| %s | %s | `%s` | %.3f | %.3f | %.3f | **%.3f** | %.3f | %.3f | %.3f |\n", scene.c_str(), run.c_str(), d.opacity.text().c_str(),
                    share[phantom::Myocardium][0], share[phantom::Myocardium][1], share[phantom::Myocardium][2], mean(phantom::Myocardium),
                    mean(phantom::BloodPool), mean(phantom::StaticTissue), mean(phantom::Background));
        std::fflush(stdout);
      }
      cv::Mat row;
      cv::hconcat(tiles, row);
      cv::resize(row, row, {}, 0.5, 0.5, cv::INTER_AREA);
      cv::imwrite((out / ("visibility-" + scene + ".png")).string(), row);
    }
  }
  std::printf("\nCSV and images written to %s\n", out.string().c_str());
  return 0;
}
