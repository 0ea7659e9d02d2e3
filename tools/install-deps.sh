#!/usr/bin/env bash
# Installs every build, run and test dependency of motiontf from Debian 12
# packages. Idempotent: packages already present are not touched, and with
# nothing missing the script does no network access and needs no root.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config
  # DICOM, imaging, visualisation
  libdcmtk-dev dcmtk zlib1g-dev
  # keyed hashes (HMAC-SHA-256) in the anonymiser's mapping
  libssl-dev
  libinsighttoolkit5-dev
  libvtk9-dev libvtk9-qt-dev
  qtbase5-dev libqt5opengl5-dev qttools5-dev-tools
  # OpenCL: loader, headers and the PoCL CPU device (needs ld at kernel build)
  ocl-icd-opencl-dev opencl-headers opencl-c-headers opencl-clhpp-headers pocl-opencl-icd clinfo binutils
  # libraries we use instead of writing our own
  nlohmann-json3-dev libcli11-dev libxxhash-dev
  # tests: GoogleTest, X server and Mesa for GUI/VTK tests, peers
  libgtest-dev libgmock-dev xvfb xauth libgl1-mesa-dri mesa-utils
  dcm2niix ffmpeg dicom3tools
  # PACS tests: a real Orthanc on loopback, its REST API read with curl
  orthanc orthanc-dev curl
  # cohort runs: Snakemake, and a one-node Slurm (with munge) for its test
  snakemake slurm-wlm munge
  # make evaluation: peak memory of whole commands
  time
  # export: FFmpeg's libraries encode video, browser loops and PNG frames
  libavcodec-dev libavformat-dev libavutil-dev libswscale-dev
  # flow peers: ITK demons (FFT module links FFTW), OpenCV dense and sparse flow; plots
  libfftw3-dev libopencv-dev python3-matplotlib
  python3-numpy python3-opencv
  # fuzzing (make fuzz): clang with libFuzzer and its sanitizer runtimes
  clang-14 libclang-rt-14-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${#missing[@]} missing packages: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
