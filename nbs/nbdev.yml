project:
  output-dir: docs

website:
  title: "longdancediff"
  site-url: "https://longdancediff.github.io/longdancediff"
  description: "A literate reference implementation of LongDanceDiff: long-term dance generation with a conditional diffusion model"
  repo-branch: main
  repo-url: "https://github.com/longdancediff/longdancediff"

format-links:
  - html
  - format: commonmark
    text: Markdown
