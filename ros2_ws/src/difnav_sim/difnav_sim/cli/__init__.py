"""The simulator's command lines (the nodes have their own mains): each parses arguments and calls
the library."""
