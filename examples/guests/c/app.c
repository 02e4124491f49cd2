/* A patrol adversary in C: "tit for tat".
 *
 * It plays action 0 first, then whatever the opponent played last (as the matcher in
 * matching pennies, it beats an opponent that repeats itself). It fits any discrete action
 * space and refuses boxes. Built with clang, wit-bindgen's C bindings and
 * `wasm-tools component new` (see build.sh); it imports nothing.
 */
#include <stdlib.h>
#include <string.h>

#include "adversary.h"

static uint32_t obs_size = 1;
static uint32_t n = 2;
static uint32_t next = 0;

void exports_patrol_policy_agent_describe(exports_patrol_policy_agent_spec_t *ret) {
    adversary_string_dup(&ret->name, "c-tit-for-tat");
    ret->obs_size = obs_size;
    ret->action_space.tag = EXPORTS_PATROL_POLICY_AGENT_ACTION_SPACE_DISCRETE;
    ret->action_space.val.discrete = n;
}

bool exports_patrol_policy_agent_fit(uint32_t size, exports_patrol_policy_agent_action_space_t *space,
                                     adversary_string_t *err) {
    bool ok = space->tag == EXPORTS_PATROL_POLICY_AGENT_ACTION_SPACE_DISCRETE && space->val.discrete >= 1;
    if (ok) {
        obs_size = size;
        n = space->val.discrete;
        next = 0;
    } else {
        adversary_string_dup(err, "c-tit-for-tat plays discrete action spaces only");
    }
    /* Arguments are the callee's to free. */
    exports_patrol_policy_agent_action_space_free(space);
    return ok;
}

void exports_patrol_policy_agent_reset(uint64_t seed) { (void)seed; }

void exports_patrol_policy_agent_act(adversary_list_f32_t *observation,
                                     exports_patrol_policy_agent_distribution_t *ret) {
    adversary_list_f32_free(observation);
    ret->tag = EXPORTS_PATROL_POLICY_AGENT_DISTRIBUTION_EXACT;
    ret->val.exact.tag = EXPORTS_PATROL_POLICY_AGENT_ACTION_DISCRETE;
    ret->val.exact.val.discrete = next;
}

void exports_patrol_policy_agent_observe(float reward, exports_patrol_policy_agent_action_t *opponent,
                                         bool done) {
    (void)reward;
    (void)done;
    if (opponent != NULL) {
        if (opponent->tag == EXPORTS_PATROL_POLICY_AGENT_ACTION_DISCRETE && opponent->val.discrete < n) {
            next = opponent->val.discrete;
        }
        exports_patrol_policy_agent_action_free(opponent);
    }
}
