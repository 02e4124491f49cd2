//! `patrol_starcraft_economy`: the scripted `starcraft` strategy "economy" (world `adversary`), the
//! very code of `patrol_games::starcraft::scripted_action(Strategy::Economy, ..)`. It plays either
//! seat of `starcraft` (obs 137, discrete(30)) and refuses any other side.

patrol_starcraft_scripted::scripted_guest!(Economy, "starcraft-economy");
