# The answer to one instruction: candidate areas ranked best first.

uint8 STATUS_OK = 0       # every configured area was scored
uint8 STATUS_PARTIAL = 1  # some areas were scored, others are listed in unscored
uint8 STATUS_ERROR = 2    # nothing was scored; message says why

# stamp: when the answer was made (the node's clock, sim time under use_sim_time).
std_msgs/Header header
# 1 for the node's first instruction, counting every instruction received.
uint64 sequence
# The instruction and the context sentence as used.
string instruction
string context
# True when no context had been received and the default was used.
bool context_defaulted
# Words of the sentences the language model did not know (ignored when scoring).
string[] unknown_words
uint8 status
string message
TargetAreaLikelihood[] areas
UnscoredArea[] unscored
# Milliseconds from receiving the instruction to publishing this answer.
float32 latency_ms
