# Builds the documentation site from the notebooks with nbdev and Quarto and publishes it to GitHub Pages.
# In the repository's settings, Pages must take its source from "GitHub Actions".
name: Deploy docs to GitHub Pages

on:
  push:
    branches: [main]
  workflow_dispatch:

permissions:
  contents: read
  pages: write
  id-token: write

concurrency:
  group: pages
  cancel-in-progress: false

jobs:
  build:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    env:
      # torch==2.13.0 then resolves to the CPU build (2.13.0+cpu) instead of the multi-GB CUDA one
      PIP_EXTRA_INDEX_URL: https://download.pytorch.org/whl/cpu
      PIP_DISABLE_PIP_VERSION_CHECK: "1"
      MPLBACKEND: Agg
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: pyproject.toml
      - uses: quarto-dev/quarto-actions/setup@v2
      - name: Install the package and nbdev
        run: |
          pip install torch==2.13.0
          pip install -e ".[dev]"
      - name: Build the site (nbdev-docs renders nbs/ with Quarto into docs/)
        run: nbdev-docs
      - uses: actions/configure-pages@v5
      - uses: actions/upload-pages-artifact@v3
        with:
          path: docs

  deploy:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - name: Publish to GitHub Pages
        id: deployment
        uses: actions/deploy-pages@v4
