// A patrol adversary in JavaScript: "win-stay, lose-shift".
//
// It keeps playing its last action after a non-negative reward and moves to the next action
// after a negative one (a classic strategy for repeated games; in matching pennies it
// exploits an opponent that repeats itself). It fits any discrete action space and refuses
// boxes. Built with jco componentize (see build.sh); it imports nothing.

let obsSize = 1;
let n = 2;
let current = 0;

export const agent = {
  describe() {
    return {
      name: "javascript-win-stay-lose-shift",
      obsSize,
      actionSpace: { tag: "discrete", val: n },
    };
  },
  fit(size, space) {
    if (space.tag !== "discrete" || space.val < 1) {
      throw "javascript-win-stay-lose-shift plays discrete action spaces only";
    }
    obsSize = size;
    n = space.val;
    current = 0;
  },
  reset(_seed) {},
  act(_observation) {
    return { tag: "exact", val: { tag: "discrete", val: current } };
  },
  observe(reward, _opponent, _done) {
    if (Number.isFinite(reward) && reward < 0) {
      current = (current + 1) % n;
    }
  },
};
