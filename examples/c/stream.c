/* wayglass's C ABI at work: what `wayglass stream` does, in C.
 *
 *   stream CONFIG_JSON < poses.jsonl > frames.rgba
 *
 * CONFIG_JSON holds what stream's options hold, e.g.
 *   '{"from": "60.1710,24.9421", "to": "Ateneum", "display": "vuzix-m100"}'
 * Each pose line on stdin (JSON, as stream takes it) gives a frame per eye
 * on stdout, raw RGBA8, straight alpha: the left eye's whole frame, then
 * the right's in stereo, as stream writes them. A line the session refuses
 * gives a transparent frame and a warning, as in stream; blank lines give
 * none. Exit status: 0, 2 for a bad config, 1 for anything else.
 *
 * Build (from the repository's root, once `cargo build -p wayglass-capi`
 * has made target/debug/libwayglass_capi.so):
 *   cc -std=c11 -Wall -Wextra -I include examples/c/stream.c \
 *      -L target/debug -lwayglass_capi -o stream
 *   LD_LIBRARY_PATH=target/debug ./stream '{...}' < poses.jsonl > out.rgba
 */
#define _POSIX_C_SOURCE 200809L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wayglass.h"

/* Whether the line holds nothing but white space. */
static int blank(const char *line) {
    for (; *line; line++) {
        if (!strchr(" \t\r\n", *line)) {
            return 0;
        }
    }
    return 1;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s CONFIG_JSON < poses.jsonl > frames.rgba\n", argv[0]);
        return 2;
    }
    char *error = NULL;
    wg_session *s = wg_session_new(argv[1], &error);
    if (!s) {
        fprintf(stderr, "stream: %s\n", error ? error : "no session");
        wg_string_free(error);
        return 2;
    }
    uint32_t width = 0, height = 0;
    wg_session_size(s, &width, &height);
    uint32_t eyes = wg_session_eyes(s);
    size_t len = (size_t)width * height * 4;
    size_t eye_row = (size_t)width / eyes * 4;
    uint8_t *frame = malloc(len);
    uint8_t *eye = malloc(len / eyes);
    if (!frame || !eye) {
        fprintf(stderr, "stream: out of memory\n");
        return 1;
    }
    fprintf(stderr, "stream: wayglass %s, %u x %u, %u eye(s)\n", wg_version(), width, height, eyes);
    char *line = NULL;
    size_t cap = 0;
    int status = 0;
    for (unsigned long n = 1; getline(&line, &cap, stdin) >= 0; n++) {
        if (blank(line)) {
            continue;
        }
        int r = wg_session_frame(s, line, frame, len, &error);
        if (r == 1) {
            fprintf(stderr, "stream: stdin:%lu: %s\n", n, error);
            wg_string_free(error);
            status = 1;
            break;
        }
        if (r == 2) {
            /* The frame is transparent: sent all the same. */
            fprintf(stderr, "stream: warning: stdin:%lu: %s; sent a blank frame\n", n, error);
            wg_string_free(error);
            error = NULL;
        }
        /* The whole frame holds the eyes side by side: each eye's rows
           out of it, one eye after the other. */
        for (uint32_t e = 0; e < eyes; e++) {
            for (uint32_t y = 0; y < height; y++) {
                memcpy(eye + y * eye_row, frame + (size_t)y * width * 4 + e * eye_row, eye_row);
            }
            if (fwrite(eye, 1, len / eyes, stdout) != len / eyes) {
                fprintf(stderr, "stream: cannot write stdout\n");
                status = 1;
                break;
            }
        }
        if (status) {
            break;
        }
    }
    free(line);
    free(eye);
    free(frame);
    wg_session_free(s);
    if (fflush(stdout) != 0) {
        return 1;
    }
    return status;
}
