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

    uint32_t messages = 0;
    if ((s = lfsn_engine_validation_messages(engine, &messages)) != LFSN_STATUS_OK) return fail("lfsn_engine_validation_messages", s);
    printf("validation messages: %u\n", messages);
    free(frame);
    lfsn_engine_destroy(engine);
    return messages == 0 ? 0 : 3;
}
