from owmm_cli.main import main

main()
