# A candidate area that could not be scored for an instruction, and why.

uint8 REASON_NO_OBSERVATION = 0  # live area never captured (head has not looked at it)
uint8 REASON_BAD_OBSERVATION = 1 # its observation was refused (see message)

string area_id
string furniture
uint8 reason
string message
