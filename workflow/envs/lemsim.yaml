# For `snakemake --sdm conda` users; the pip route (README) needs none of this.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python>=3.11
  - pip
  - pip:
      - -e ../..
