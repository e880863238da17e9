from sim_worker.cli import main

main()
