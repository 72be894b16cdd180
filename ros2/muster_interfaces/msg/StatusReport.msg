# A service's periodic status report (muster.status/1), as the dashboard reads it.

string ROLE_LEARNER=learner
string ROLE_ALLOCATOR=allocator

# ROLE_LEARNER or ROLE_ALLOCATOR.
string role
# The service's id in its fleet.
string id
# Report sequence number of that service.
uint64 seq
# Model version the service holds (0: none yet).
uint64 model_version
# Unix time the service published the report, in milliseconds.
uint64 published_ms
# The whole report (muster.status/1 JSON; docs/bus.md lists its fields).
string report_json
