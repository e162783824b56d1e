"""Domain commands of the kneecosim CLI (geometry, identification, report): they call
kneecosim.models and kneecosim.orchestration; the master itself stays knee-agnostic."""
