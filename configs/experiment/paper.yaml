# The paper's sizes and budgets, none of our options (the default; hours to days on 2 CPU cores).
#
# Paper sizes: nothing is shrunk.
{}
