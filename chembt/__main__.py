from chembt.cli import console_main

console_main()
