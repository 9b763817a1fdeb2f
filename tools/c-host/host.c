/* An example host: renders and synthesises one light field through the C ABI of lfsn.
 *
 *   host SCENE [WEIGHTS] [OUT.rgba]
 *
 * SCENE is a scene file or built-in name, WEIGHTS an optional safetensors file (without it all
 * 36 views are ray cast). Prints the frame size, the memory estimate and the mean alpha of the
 * corner and of a synthesised view; with OUT, writes the raw frame (36 x H x W x RGBA f32).
 * Also checks that bad calls fail cleanly. Exit status 0 on success. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "lfsn.h"

static int fail(const char *what, LfsnStatus s) {
    fprintf(stderr, "host: %s failed (status %d): %s\n", what, (int)s, lfsn_last_error());
    return 1;
}

/* Counts the failed calls lfsn reports through the error callback. */
static void on_error(LfsnStatus status, const char *message, void *user) {
    int *count = user;
    if (status != LFSN_STATUS_OK && message && message[0]) ++*count;
}

static double mean_alpha(const float *view, size_t pixels) {
    double sum = 0.0;
    for (size_t i = 0; i < pixels; ++i) sum += view[4 * i + 3];
    return sum / (double)pixels;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: host SCENE [WEIGHTS] [OUT.rgba]\n");
        return 2;
    }
    /* The library is the header's version. */
    uint32_t want = LFSN_VERSION_MAJOR << 16 | LFSN_VERSION_MINOR << 8 | LFSN_VERSION_PATCH;
    if (lfsn_version() != want) {
        fprintf(stderr, "host: library version %x, header %x\n", lfsn_version(), want);
        return 1;
    }
    int errors_seen = 0;
    lfsn_set_error_callback(on_error, &errors_seen);
    /* What the scene will need, before any engine exists. */
    uint64_t planned = 0;
    LfsnStatus s = lfsn_estimate_memory(argv[1], argc > 2 ? argv[2] : NULL, &planned);
    if (s != LFSN_STATUS_OK) return fail("lfsn_estimate_memory", s);
    /* A limit below the scene's own need is refused when it loads, and nothing is allocated. */
    uint64_t scene_only = 0;
    if ((s = lfsn_estimate_memory(argv[1], NULL, &scene_only)) != LFSN_STATUS_OK) return fail("lfsn_estimate_memory", s);
    LfsnEngine *tight = NULL;
    if ((s = lfsn_engine_create(LFSN_BACKEND_AUTO, LFSN_PRECISION_F16, NULL, scene_only / 2, &tight)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_create", s);
    if (lfsn_engine_load_scene(tight, argv[1]) != LFSN_STATUS_LIMIT) {
        fprintf(stderr, "host: the memory limit was not honoured\n");
        return 1;
    }
    lfsn_engine_destroy(tight);

    /* The engine reads no environment: this host passes on its own LFSN_VALIDATION. */
    const char *validation = getenv("LFSN_VALIDATION");
    char settings[64];
    snprintf(settings, sizeof settings, "LFSN_VALIDATION=%s\n", validation ? validation : "off");
    LfsnEngine *engine = NULL;
    if (lfsn_engine_create_with_settings(LFSN_BACKEND_AUTO, LFSN_PRECISION_F16, "LFSN_NO_SUCH=1", 0, &engine) !=
            LFSN_STATUS_INVALID_ARGUMENT ||
        engine != NULL || strstr(lfsn_last_error(), "LFSN_NO_SUCH") == NULL) {
        fprintf(stderr, "host: an unknown setting was not reported\n");
        return 1;
    }
    s = lfsn_engine_create_with_settings(LFSN_BACKEND_AUTO, LFSN_PRECISION_F16, settings, 0, &engine);
    if (s != LFSN_STATUS_OK) return fail("lfsn_engine_create_with_settings", s);

    /* Bad calls return errors with messages, and leave the engine usable. */
    if (lfsn_engine_load_scene(engine, "/no/such/scene.toml") != LFSN_STATUS_INPUT || strlen(lfsn_last_error()) == 0) {
        fprintf(stderr, "host: a missing scene was not reported\n");
        return 1;
    }
    if (lfsn_engine_load_scene(engine, NULL) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a null scene was not reported\n");
        return 1;
    }
    if (errors_seen < 2) {
        fprintf(stderr, "host: the error callback saw %d failed calls, expected at least 2\n", errors_seen);
        return 1;
    }
    lfsn_set_error_callback(NULL, NULL);
    if (lfsn_engine_render(engine, NULL, 0) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: rendering without a scene was not reported\n");
        return 1;
    }

    if ((s = lfsn_engine_load_scene(engine, argv[1])) != LFSN_STATUS_OK) return fail("lfsn_engine_load_scene", s);
    if (argc > 2 && (s = lfsn_engine_load_weights(engine, argv[2])) != LFSN_STATUS_OK) return fail("lfsn_engine_load_weights", s);
    if (lfsn_engine_set_camera(engine, 0.0f / 0.0f, 0.0f, 300.0f) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a NaN camera was not reported\n");
        return 1;
    }
    if ((s = lfsn_engine_set_camera(engine, 20.0f, 10.0f, 300.0f)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_camera", s);

    uint32_t width = 0, height = 0;
    size_t floats = 0;
    uint64_t bytes = 0;
    if ((s = lfsn_engine_frame_size(engine, &width, &height, &floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_frame_size", s);
    if ((s = lfsn_engine_memory_estimate(engine, &bytes)) != LFSN_STATUS_OK) return fail("lfsn_engine_memory_estimate", s);
    float *frame = malloc(floats * sizeof(float));
    if (!frame) return 1;
    if (lfsn_engine_render(engine, frame, floats - 1) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a short buffer was not reported\n");
        return 1;
    }
    if ((s = lfsn_engine_render(engine, frame, floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_render", s);
    size_t pixels = (size_t)width * height;
    if (bytes != planned) {
        fprintf(stderr, "host: the estimate changed after loading (%llu, %llu)\n", (unsigned long long)planned,
                (unsigned long long)bytes);
        return 1;
    }
    printf("frame %ux%u, %zu floats, estimate %llu bytes\n", width, height, floats, (unsigned long long)bytes);
    printf("mean alpha: corner %.6f, view 1 %.6f\n", mean_alpha(frame, pixels), mean_alpha(frame + 4 * pixels, pixels));
    if (argc > 3) {
        FILE *f = fopen(argv[3], "wb");
        if (!f || fwrite(frame, sizeof(float), floats, f) != floats) return 1;
        fclose(f);
    }
    /* Layered synthesis: a bad layer count is reported; with 8 layers a corner is its own layers
     * composited, which gives the ray-cast corner back up to float rounding. */
    if (lfsn_engine_set_layers(engine, 100000) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a bad layer count was not reported\n");
        return 1;
    }
    float *layered = malloc(floats * sizeof(float));
    if (!layered) return 1;
    if ((s = lfsn_engine_set_layers(engine, 8)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_layers", s);
    if ((s = lfsn_engine_render(engine, layered, floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_render (layers)", s);
    double corner_diff = 0.0;
    for (size_t i = 0; i < 4 * pixels; ++i) {
        double d = fabs((double)layered[i] - (double)frame[i]);
        if (d > corner_diff) corner_diff = d;
    }
    printf("layered: corner differs by %.3e, mean alpha view 1 %.6f\n", corner_diff, mean_alpha(layered + 4 * pixels, pixels));
    /* Sources: a repeated view is reported; from the centre camera view 1 is synthesised too. */
    const uint32_t twice[2] = {0, 0};
    if (lfsn_engine_set_layer_sources(engine, twice, 2) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a repeated source view was not reported\n");
        return 1;
    }
    if ((s = lfsn_engine_set_layer_sources(engine, NULL, 0)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_layer_sources (centre)", s);
    if ((s = lfsn_engine_render(engine, layered, floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_render (centre)", s);
    printf("layered from the centre: mean alpha view 1 %.6f\n", mean_alpha(layered + 4 * pixels, pixels));
    const uint32_t corners[4] = {0, 5, 30, 35};
    if ((s = lfsn_engine_set_layer_sources(engine, corners, 4)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_layer_sources (corners)", s);
    if ((s = lfsn_engine_render(engine, layered, floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_render (layers)", s);
    /* The error bound on layered frames: a bad bound is reported; under a strict one every
     * synthesised view is probed and meets it at its probes, and the host learns what was ray
     * cast, view by view and tile by tile. */
    if (lfsn_engine_set_bound(engine, 500.0, -1.0, 8, 16, 0) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a bad bound was not reported\n");
        return 1;
    }
    LfsnBoundFrame bf;
    if (lfsn_engine_bound_frame(engine, &bf) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a bound report before any probed frame was not refused\n");
        return 1;
    }
    if ((s = lfsn_engine_set_bound(engine, 60.0, 1.0, 4, 8, 7)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_bound", s);
    if ((s = lfsn_engine_render(engine, layered, floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_render (bound)", s);
    if ((s = lfsn_engine_bound_frame(engine, &bf)) != LFSN_STATUS_OK) return fail("lfsn_engine_bound_frame", s);
    uint32_t tiles_seen = 0, failing = 0;
    for (uint32_t v = 0; v < 36; ++v) {
        LfsnBoundView bv;
        uint32_t tiles[4096];
        size_t count = 0;
        if ((s = lfsn_engine_bound_view(engine, v, &bv, tiles, 4096, &count)) != LFSN_STATUS_OK) return fail("lfsn_engine_bound_view", s);
        if (bv.probed && !bv.meets_bound) failing += 1;
        if (bv.rerendered == LFSN_RERENDERED_TILES) tiles_seen += (uint32_t)count;
    }
    printf("bound: %u views probed, %u views and %u tiles ray cast, %u failing, %llu probe rays\n", bf.views_probed,
           bf.views_rerendered, bf.tiles_rerendered, failing, (unsigned long long)bf.probe_rays);
    if (bf.views_probed != 32 || failing != 0 || tiles_seen != bf.tiles_rerendered || bf.failing_views != 0) {
        fprintf(stderr, "host: the bound's report does not add up\n");
        return 1;
    }
    if ((s = lfsn_engine_set_bound(engine, 0.0, -1.0, 0, 0, 0)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_bound (off)", s);
    if ((s = lfsn_engine_set_layer_refinement(engine, 0.0f)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_set_layer_refinement (off)", s);
    if ((s = lfsn_engine_set_layers(engine, 0)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_layers (off)", s);
    free(layered);

    /* The device against lfsn's reference, kernel by kernel; the report comes back as JSON,
     * and a buffer short of its size is refused. */
    size_t need = 0;
    if ((s = lfsn_verify(engine, 1, &need)) != LFSN_STATUS_OK) return fail("lfsn_verify", s);
    char small[8];
    if (lfsn_verify_report(engine, small, sizeof small) != LFSN_STATUS_INVALID_ARGUMENT || need <= sizeof small) {
        fprintf(stderr, "host: a short report buffer was not refused\n");
        return 1;
    }
    char *report = malloc(need);
    if (!report) return 1;
    if ((s = lfsn_verify_report(engine, report, need)) != LFSN_STATUS_OK) return fail("lfsn_verify_report", s);
    if (strlen(report) + 1 != need || strstr(report, "\"passed\":true") == NULL) {
        fprintf(stderr, "host: the verify report is not the one lfsn_verify sized, or does not pass\n");
        return 1;
    }
    printf("verify: %zu bytes of report, passed\n", need);
    free(report);

    /* A Looking Glass-style display: its row of views, laid out in its quilt, rendered straight
     * into the host's buffer. A bad rig key is refused; the networks refuse the row. */
    if (lfsn_engine_set_rig(engine, "views = [0, 4]") != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a rig of no views was not refused\n");
        return 1;
    }
    if ((s = lfsn_engine_set_rig(engine, "display = \"looking-glass-portrait\"\nsize = [6, 8]")) != LFSN_STATUS_OK)
        return fail("lfsn_engine_set_rig", s);
    uint32_t rig_rows = 0, rig_cols = 0, q_cols = 0, q_rows = 0, q_w = 0, q_h = 0;
    size_t q_bytes = 0;
    if ((s = lfsn_engine_rig_views(engine, &rig_rows, &rig_cols)) != LFSN_STATUS_OK) return fail("lfsn_engine_rig_views", s);
    if ((s = lfsn_engine_quilt_size(engine, &q_cols, &q_rows, &q_w, &q_h, &q_bytes)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_quilt_size", s);
    if (rig_rows != 1 || rig_cols != 48 || q_cols != 8 || q_rows != 6 || q_w != 48 || q_h != 48 || q_bytes != 48 * 48 * 4) {
        fprintf(stderr, "host: rig %ux%u, quilt %ux%u of %ux%u px (%zu bytes)\n", rig_rows, rig_cols, q_cols, q_rows, q_w, q_h, q_bytes);
        return 1;
    }
    unsigned char *quilt = malloc(q_bytes);
    size_t row_floats = 0;
    uint32_t tile_w = 0, tile_h = 0;
    if ((s = lfsn_engine_frame_size(engine, &tile_w, &tile_h, &row_floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_frame_size (row)", s);
    float *row = malloc(row_floats * sizeof(float));
    if (!quilt || !row) return 1;
    if (argc > 2 && lfsn_engine_render_quilt(engine, quilt, q_bytes) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: the network rendered a 1 x 48 row\n");
        return 1;
    }
    if ((s = lfsn_engine_set_layers(engine, 4)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_layers (row)", s);
    /* A display's row: each slab terminates on its own (an unknown policy is reported). */
    if (lfsn_engine_set_layer_termination(engine, 7) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: an unknown layer termination was not reported\n");
        return 1;
    }
    if ((s = lfsn_engine_set_layer_termination(engine, LFSN_LAYER_TERMINATION_PER_LAYER)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_set_layer_termination", s);
    /* Rays whose layers reach half coverage are ray cast from the slab in front (an alpha
     * outside (0, 1] is reported). */
    if (lfsn_engine_set_layer_refinement(engine, 1.5f) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a refinement alpha of 1.5 was not reported\n");
        return 1;
    }
    if ((s = lfsn_engine_set_layer_refinement(engine, 0.5f)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_set_layer_refinement", s);
    /* The translucent remainder from alpha 1/64 on (a floor outside (0, 1] is reported). */
    if (lfsn_engine_set_layer_refinement_floor(engine, -0.5f) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a refinement floor of -0.5 was not reported\n");
        return 1;
    }
    if ((s = lfsn_engine_set_layer_refinement_floor(engine, 1.0f / 64.0f)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_set_layer_refinement_floor", s);
    if (lfsn_engine_render_quilt(engine, quilt, q_bytes - 1) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: a short quilt buffer was not refused\n");
        return 1;
    }
    if ((s = lfsn_engine_render_quilt(engine, quilt, q_bytes)) != LFSN_STATUS_OK) return fail("lfsn_engine_render_quilt", s);
    if ((s = lfsn_engine_render(engine, row, row_floats)) != LFSN_STATUS_OK) return fail("lfsn_engine_render (row)", s);
    /* View v sits in tile (v % 8, v / 8) counted from the bottom left: each of its pixels is the
     * frame's, composited over black and rounded to 8 bits. */
    unsigned mismatched = 0;
    for (uint32_t v = 0; v < 48; ++v)
        for (uint32_t y = 0; y < tile_h; ++y)
            for (uint32_t x = 0; x < tile_w; ++x) {
                const float *p = row + (((size_t)v * tile_h + y) * tile_w + x) * 4;
                size_t qy = (size_t)(5 - v / 8) * tile_h + y, qx = (size_t)(v % 8) * tile_w + x;
                const unsigned char *q = quilt + (qy * q_w + qx) * 4;
                for (int c = 0; c < 3; ++c) {
                    float f = p[c] < 0.0f ? 0.0f : (p[c] > 1.0f ? 1.0f : p[c]);
                    if (q[c] != (unsigned char)(f * 255.0f + 0.5f)) ++mismatched;
                }
                if (q[3] != 255) ++mismatched;
            }
    printf("quilt: %ux%u tiles, %ux%u px, %u channels differ from the frame\n", q_cols, q_rows, q_w, q_h, mismatched);
    if (mismatched != 0) return 1;
    /* The same frame handed over without copies where the device exports memory; elsewhere a
     * clear status says to use the copy path above. */
    LfsnQuiltExport ex;
    s = lfsn_engine_export_quilt(engine, &ex);
    if (s == LFSN_STATUS_OK) {
        if (ex.fd < 0 || ex.width != q_w || ex.height != q_h || ex.row_bytes != q_w * 4 || ex.columns != 8 ||
            ex.rows != 6 || ex.allocation_size < q_bytes) {
            fprintf(stderr, "host: the export does not describe the quilt\n");
            return 1;
        }
        if ((s = lfsn_engine_render_quilt_exported(engine)) != LFSN_STATUS_OK) return fail("lfsn_engine_render_quilt_exported", s);
        close(ex.fd);
        printf("export: exported memory\n");
        /* The frame semaphore where the device exports one; elsewhere the render call's return
         * is the signal. */
        int sem_fd = -1;
        s = lfsn_engine_export_frame_semaphore(engine, &sem_fd);
        if (s == LFSN_STATUS_OK && sem_fd >= 0) {
            if ((s = lfsn_engine_render_quilt_exported(engine)) != LFSN_STATUS_OK) return fail("lfsn_engine_render_quilt_exported (semaphore)", s);
            close(sem_fd);
            printf("export: frame semaphore\n");
        } else if (s == LFSN_STATUS_UNSUPPORTED && strstr(lfsn_last_error(), "read it then")) {
            printf("export: no semaphore export, the call's return is the signal\n");
        } else {
            return fail("lfsn_engine_export_frame_semaphore", s);
        }
    } else if (s == LFSN_STATUS_UNSUPPORTED && strstr(lfsn_last_error(), "render_quilt")) {
        printf("export: unsupported, copy path\n");
    } else {
        return fail("lfsn_engine_export_quilt", s);
    }
    if ((s = lfsn_engine_set_layers(engine, 0)) != LFSN_STATUS_OK) return fail("lfsn_engine_set_layers (off)", s);
    if ((s = lfsn_engine_set_rig(engine, "")) != LFSN_STATUS_OK) return fail("lfsn_engine_set_rig (scene's)", s);
    free(quilt);

    /* The fallback everywhere: an engine on the reference backend has no memory to export. */
    LfsnEngine *cpu = NULL;
    if ((s = lfsn_engine_create(LFSN_BACKEND_REFERENCE, LFSN_PRECISION_F32, NULL, 0, &cpu)) != LFSN_STATUS_OK)
        return fail("lfsn_engine_create (reference)", s);
    if ((s = lfsn_engine_load_scene(cpu, argv[1])) != LFSN_STATUS_OK) return fail("lfsn_engine_load_scene (reference)", s);
    if (lfsn_engine_export_quilt(cpu, &ex) != LFSN_STATUS_UNSUPPORTED || !strstr(lfsn_last_error(), "copy path")) {
        fprintf(stderr, "host: the reference backend did not refuse the export: %s\n", lfsn_last_error());
        return 1;
    }
    int no_fd = -1;
    if (lfsn_engine_export_frame_semaphore(cpu, &no_fd) != LFSN_STATUS_UNSUPPORTED || no_fd != -1 ||
        lfsn_engine_export_frame_semaphore(cpu, NULL) != LFSN_STATUS_INVALID_ARGUMENT) {
        fprintf(stderr, "host: the reference backend did not refuse the semaphore: %s\n", lfsn_last_error());
        return 1;
    }
    lfsn_engine_destroy(cpu);
    free(row);

    uint32_t messages = 0;
    if ((s = lfsn_engine_validation_messages(engine, &messages)) != LFSN_STATUS_OK) return fail("lfsn_engine_validation_messages", s);
    printf("validation messages: %u\n", messages);
    free(frame);
    lfsn_engine_destroy(engine);
    return messages == 0 ? 0 : 3;
}
