from wscli.cli import main

main()
