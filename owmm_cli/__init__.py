"""The `owmm` command line (`owmm_cli.main:main`, or `python -m owmm_cli`): the only
package that imports the core (`owmm_logs`), the sources (`recorders`) and the consumers
(`replayers`). Each module holds the commands of one job; `main` registers them."""
