//! `patrol_starcraft_tech`: the scripted `starcraft` strategy "tech" (world `adversary`), the
//! very code of `patrol_games::starcraft::scripted_action(Strategy::Tech, ..)`. It plays either
//! seat of `starcraft` (obs 137, discrete(30)) and refuses any other side.

patrol_starcraft_scripted::scripted_guest!(Tech, "starcraft-tech");
