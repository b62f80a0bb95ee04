from shapecast.cli.main import main

main()
