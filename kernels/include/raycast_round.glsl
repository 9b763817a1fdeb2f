// One round of raycast.comp's march: the walk to the next runs of cells that are not empty
// (with skipping) and the march loop through them. Text included into main() twice, where its
// variables are in scope: once on its own before the loop that repeats rounds, and once as
// that loop's body (see there). It declares the round's exits (crossing, leave_run, restart,
// cross_lo, cross_value) for the code after it.
    bool crossing = false;
    bool leave_run = false;
    bool restart = false;
    float cross_lo = 0.0;
    float cross_value = 0.0;
#if SKIP
    // Walk the cells until sample i lies in a run of cells that are not empty (phase 0), on to
    // the end of that run (1: the first empty cell after it, the grid's edge or the exit), over
    // the empty cells after it (2) and through the next run (3). The march loop samples the
    // run and jumps the gap to the next on its own, so lanes meet in the walk only at every
    // second stretch of empty space. Steps past phase 0 leave sample i where it is and do not
    // count against the budget: a ray must advance in every dispatch however small the
    // budget, and they are at most the cells the ray crosses.
    uint phase = 0u;
    for (; it < budget && !done; it += phase == 0u ? 1u : 0u) {
        float t = sample_t(i, jitter);
        if (t >= t_exit) {
            done = true;
            break;
        }
        if (phase == 0u && t < t_run_end) {
            break;
        }
        float t_cell = min(min(exits.x, exits.y), exits.z);
        if (phase == 0u && !empty && t < t_cell) {
            phase = 1u;
        }
        if (phase != 0u && t_cell >= t_exit) {
            // The ray leaves the box in this cell.
            end_walk(phase, t_cell, t_run_end, t_next_end);
            break;
        }
        // Leave an empty cell: skip its remaining samples (all of alpha 0).
        if (phase == 0u && empty) {
            if (t_cell >= t_exit) {
                done = true;
                break;
            }
            i = max(i, first_sample_at(t_cell, jitter));
            prev_bits = NO_PREV;
        }
        int axis = exits.x <= exits.y ? (exits.x <= exits.z ? 0 : 2) : (exits.y <= exits.z ? 1 : 2);
        cell[axis] += stp[axis];
        if (cell[axis] < 0 || cell[axis] >= g_cells[axis]) {
            if (phase == 0u) {
                done = true;
                break;
            }
            // The grid's edge: the walk steps out once the march is past this cell.
            cell[axis] -= stp[axis];
            end_walk(phase, t_cell, t_run_end, t_next_end);
            break;
        }
        exits = cell_exits(cell, o, inv_d, moving, stp);
        empty = is_empty(cell);
        if (phase == 1u && empty) {
            t_run_end = t_cell;
            phase = 2u;
        } else if (phase == 2u && !empty) {
            t_next_start = t_cell;
            phase = 3u;
        } else if (phase == 3u && empty) {
            t_next_end = t_cell;
            break;
        }
    }
#endif
    // Sample i's value is fetched before the loop and then one iteration ahead: each iteration
    // fetches the next sample's before classifying and compositing its own, so that on lavapipe
    // the next sample's gathers overlap this one's lookup and compositing. The next sample is
    // i + 1, or the first of the next run where i + 1 lies past this one; a jump decided by
    // compositing (a slab's termination) starts the walk again from the sample it lands on.
#if SKIP
    // The run's and the next run's bounds as sample indices (the first sample at or past each),
    // so that the march loop compares integers; samples past the exit are never marched.
    uint i_run_end = first_sample_at(min(t_run_end, t_exit), jitter);
    uint i_next_start = t_next_start >= 0.0 ? first_sample_at(t_next_start, jitter) : DONE;
    uint i_next_end = first_sample_at(min(t_next_end, t_exit), jitter);
#endif
    vec3 p_first = sample_pos(o, d, sample_t(i, jitter));
    float value = sample_volume(p_first);
    vec3 grad = SHADING ? gradient(p_first) : vec3(0.0);
    for (; it < budget && !done; ++it) {
        float t = sample_t(i, jitter);
        if (i >= i_exit) {
            done = true;
            break;
        }
#if SKIP
        // Past the run with no next run known (a gap was already taken with the step onto it).
        if (i >= i_run_end) {
            leave_run = true;
            break;
        }
#endif
        uint i_next = i + 1u;
        bool gap = false;
#if SKIP
        if (i_next >= i_run_end && i_next_start != DONE) {
            // Over the gap to the next run (its cells were all empty).
            i_next = max(i_next, i_next_start);
            gap = true;
        }
#endif
        vec3 p_next = sample_pos(o, d, sample_t(i_next, jitter));
        float value_next = sample_volume(p_next);
        vec3 grad_next = SHADING ? gradient(p_next) : vec3(0.0);
        vec3 p = sample_pos(o, d, t);
        // Clipped samples contribute nothing; planes a scene does not use are not compiled in.
        bool clip = CLIP_PLANES > 0u && clipped(g_clip0, p)
                || CLIP_PLANES > 1u && clipped(g_clip1, p)
                || CLIP_PLANES > 2u && clipped(g_clip2, p)
                || CLIP_PLANES > 3u && clipped(g_clip3, p);
        bool slab_done = false;
        if (!clip) {
            if (LAYERED) {
                uint k = layer_of(t, len);
                if (k > cur_k) {
                    out_rgba[base + cur_k * view_px] = acc;
                    precise float af = a_front + (1.0 - a_front) * acc.a;
                    a_front = af;
                    acc = vec4(0.0);
                    cur_k = k;
                    if (LAYER_RANGES && k >= pc.layer_end) {
                        break;
                    }
                }
            }
            if (ISO) {
                bool above = value >= iso;
                if (prev_bits != NO_PREV && (uintBitsToFloat(prev_bits) >= iso) != above) {
                    crossing = true;
                    cross_lo = sample_t(i - 1u, jitter);
                    cross_value = value;
                    break;
                }
                prev_bits = floatBitsToUint(value);
            }
            vec4 s = classify(value);
            if ((SHADING || GI) && s.a > 0.0) {
                s.rgb = light_sample(s.rgb, p, SHADING, grad, to_eye, half_vec);
            }
            precise float w = (1.0 - acc.a) * s.a;
            precise vec3 rgb = acc.rgb + w * s.rgb;
            precise float alpha = acc.a + w;
            acc = vec4(rgb, alpha);
            if (ray_termination) {
                precise float total = a_front + (1.0 - a_front) * acc.a;
                if (total >= ert) {
                    done = true;
                }
            } else if (acc.a >= ert) {
                if (!LAYERED || cur_k + 1u >= n_layers) {
                    done = true;
                } else {
                    out_rgba[base + cur_k * view_px] = acc;
                    acc = vec4(0.0);
                    cur_k += 1u;
                    slab_done = true;
                }
            }
        }
        i = i_next;
        value = value_next;
        grad = grad_next;
        if (clip || gap) {
            prev_bits = NO_PREV;
        }
#if SKIP
        if (gap) {
            t_run_end = t_next_end;
            i_run_end = i_next_end;
            t_next_start = -1.0;
            i_next_start = DONE;
        }
#endif
        if (slab_done) {
            // Per-layer termination: on to the first sample of the next slab.
            i = max(i, first_sample_at(layer_start(cur_k, len), jitter));
            prev_bits = NO_PREV;
            restart = !(LAYER_RANGES && cur_k >= pc.layer_end);
            break;
        }
    }
