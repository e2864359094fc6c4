name: ci
on: [push, pull_request]
jobs:
  test:
    runs-on: ubuntu-latest
    container: debian:12
    steps:
      - run: apt-get update && apt-get install -y --no-install-recommends git ca-certificates sudo
      - uses: actions/checkout@v4
      # Same as .ci/run: installs packages, builds, runs ctest.
      - run: ./.ci/run
