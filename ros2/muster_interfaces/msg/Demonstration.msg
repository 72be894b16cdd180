# One demonstration of the expert: the allocation X it chose for a team Q.

# Number of tasks M (rows of x).
uint32 tasks
# Number of species S (columns of x, rows of q).
uint32 species
# Number of traits U (columns of q).
uint32 traits
# Allocation X, M x S row-major: agents of species s on task m at x[m * species + s].
uint32[] x
# Species-trait matrix Q, S x U row-major. Finite and >= 0.
float64[] q
# Agents available per species: empty (unknown), or S counts.
uint32[] available
