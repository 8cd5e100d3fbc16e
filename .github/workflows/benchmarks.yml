# Sample CI workflow (documented in the README; not run by .ci/run): benchmark every push, gate against
# the last run on main, publish the dashboard and the github-action-benchmark series.
name: benchmarks
on:
  push:
    branches: [main]
  pull_request:

jobs:
  bench:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - run: python -m venv .venv && .venv/bin/pip install -e '.[test]'
      - run: .venv/bin/geomint bench --quick --json bench.json
      # the newest bench.json uploaded by a run on main (none on the first run: the gate is skipped)
      - uses: dawidd6/action-download-artifact@v6
        with:
          workflow: benchmarks.yml
          branch: main
          name: bench
          path: base
          if_no_artifact_found: warn
      - run: |
          if [ -f base/bench.json ]; then
            .venv/bin/geomint gate base/bench.json bench.json --time-tolerance 10% --accuracy-tolerance 2x
          fi
      - run: |
          .venv/bin/geomint dashboard bench.json $( [ -f base/bench.json ] && echo base/bench.json ) --out site
          .venv/bin/geomint export-gab bench.json -o gab.json
      - uses: actions/upload-artifact@v4
        with:
          name: bench
          path: bench.json
      - uses: actions/upload-pages-artifact@v3
        with:
          path: site
      - uses: benchmark-action/github-action-benchmark@v1
        if: github.ref == 'refs/heads/main'
        with:
          tool: customSmallerIsBetter
          output-file-path: gab.json
          github-token: ${{ secrets.GITHUB_TOKEN }}
          auto-push: true
