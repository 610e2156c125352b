from gdmesh.cli import main

main()
