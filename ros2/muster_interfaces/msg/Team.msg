# A team: S species (agent types) of U traits, and how many agents of each are available.
# Matrices are row-major float64[] with their dimensions beside them.

# Number of species S (rows of q).
uint32 species
# Number of traits U (columns of q).
uint32 traits
# Species-trait matrix Q, S x U row-major: q[s * traits + u]. Finite and >= 0.
float64[] q
# Agents available per species (S).
uint32[] available
# Species names: empty, or S names.
string[] species_names
# Trait names: empty, or U names.
string[] trait_names
