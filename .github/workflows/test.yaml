# Runs the project's CI script, the same one that checks every change locally.
# The job runs in a Debian container as root, like the machines .ci/run was written for:
# the script installs ffmpeg, chromium and pandoc with apt-get (Debian's package names, no sudo).
name: CI

on:
  push:
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

concurrency:
  group: ci-${{ github.ref }}
  cancel-in-progress: true

jobs:
  test:
    runs-on: ubuntu-latest
    container:
      image: python:3.11-bookworm
      options: --shm-size=2g          # headless Chromium (the docs check) needs more than Docker's 64 MB /dev/shm
    timeout-minutes: 60
    env:
      # torch==2.13.0 then resolves to the CPU build (2.13.0+cpu) instead of the multi-GB CUDA one
      PIP_EXTRA_INDEX_URL: https://download.pytorch.org/whl/cpu
      PIP_DISABLE_PIP_VERSION_CHECK: "1"
    defaults:
      run:
        shell: bash
    steps:
      - uses: actions/checkout@v4
      - name: Let git read the checkout (the workspace belongs to the runner's user, the container runs as root)
        run: git config --global --add safe.directory "$GITHUB_WORKSPACE"
      - name: Run .ci/run
        run: bash .ci/run
