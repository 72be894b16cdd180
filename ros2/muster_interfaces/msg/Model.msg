# A learned model of the expert's trait preferences, as the learner publishes it
# (muster.model/3 on the bus, reduced to what allocation uses).

string KIND_CV_FORMULA=cv_formula
string KIND_INVERSE=inverse
string FORMULA_SCALED=scaled
string FORMULA_PAPER=paper

# Model version; grows with every update the learner publishes.
uint64 version
# Number of demonstrations N the model was learned from.
uint64 demonstrations
# How the weights were made: KIND_CV_FORMULA or KIND_INVERSE.
string kind
# The CV formula of the parameters: FORMULA_SCALED or FORMULA_PAPER.
string formula
# Number of tasks M.
uint32 tasks
# Number of traits U.
uint32 traits
# Preference weights W, M x U row-major.
float64[] weights
# Target trait aggregation Y*, M x U row-major.
float64[] y_star
# Task names: empty, or M names.
string[] task_names
# Trait names: empty, or U names.
string[] trait_names
# Id of the learner that published the model (empty when unknown).
string learner
# The whole model document (muster.model/3 JSON): CVs, parameters, inverse fit.
string document_json
