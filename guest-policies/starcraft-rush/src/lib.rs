//! `patrol_starcraft_rush`: the scripted `starcraft` strategy "rush" (world `adversary`), the
//! very code of `patrol_games::starcraft::scripted_action(Strategy::Rush, ..)`. It plays either
//! seat of `starcraft` (obs 137, discrete(30)) and refuses any other side.

patrol_starcraft_scripted::scripted_guest!(Rush, "starcraft-rush");
