"""What every package of the project shares: its base exception, atomic file output,
command-line plumbing and the set-up of worker processes.

The bottom layer: it imports no other package of the project.
"""
