/* mesh.c - a solution as a mesh a 3D viewer opens: binary PLY, and glTF
   2.0 (.gltf, JSON with the data in a base64 data URI; .glb, the binary
   container). Every element is a triangle of three vertices of its own,
   so that each corner keeps the colour the rasterizer gives it
   (qrR_vertex_colours: Gouraud-smoothed within a material and the crease
   angle, or flat): as 8-bit sRGB in PLY, as linear values in [0,1] in
   glTF's COLOR_0 (glTF's colours are linear; viewers encode them), both
   the radiance times 2^stops, clamped. The radiance itself is kept beside
   them as floats: PLY properties radiance_r, _g, _b; glTF the custom
   attribute _RADIANCE. The glTF material is unlit (KHR_materials_unlit)
   and double-sided, so a viewer shows the colours as they are and from
   both sides, as qmcrad's pictures do. Written to a temporary file and
   renamed (qrU_Out), little-endian whatever the host. */
#include <math.h>
#include <stdarg.h>
#include <string.h>

#include "qr_internal.h"

/* ---- Little-endian output ---------------------------------------------------- */

static void put_u32(unsigned char *p, uint32_t v)
{
    for (int k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k));
}

static void put_f32(unsigned char *p, float f)
{
    uint32_t v;
    memcpy(&v, &f, 4);
    put_u32(p, v);
}

/* ---- The mesh's arrays ------------------------------------------------------- */

/* Per vertex (3 an element): position, display colour (linear, clamped),
   radiance; and the box of the positions (glTF wants it). */
typedef struct Mesh {
    size_t nvert;
    float (*pos)[3], (*col)[3], (*rad)[3];
    float lo[3], hi[3];
} Mesh;

static void mesh_free(Mesh *m)
{
    QR_FREE(m->pos);
    QR_FREE(m->col);
    QR_FREE(m->rad);
    memset(m, 0, sizeof *m);
}

static int mesh_build(Mesh *m, const qr_Solution *sol, const qr_RenderOptions *opt,
                      double stops)
{
    memset(m, 0, sizeof *m);
    m->nvert = 3 * sol->nelements;
    size_t n = m->nvert + 1;
    m->pos = QR_MALLOC(n * sizeof *m->pos);
    m->col = QR_MALLOC(n * sizeof *m->col);
    m->rad = QR_MALLOC(n * sizeof *m->rad);
    if (!m->pos || !m->col || !m->rad ||
        qrR_vertex_colours(sol, opt->flat, opt->crease, m->col) != QR_OK) {
        mesh_free(m);
        return QR_ENOMEM;
    }
    double scale = exp2(stops);
    for (int k = 0; k < 3; k++) m->lo[k] = INFINITY, m->hi[k] = -INFINITY;
    for (size_t v = 0; v < m->nvert; v++) {
        const qr_Element *e = &sol->elements[v / 3];
        for (int k = 0; k < 3; k++) {
            m->rad[v][k] = m->col[v][k];
            double c = m->col[v][k] * scale;
            m->col[v][k] = (float)(c > 1 ? 1 : c > 0 ? c : 0);  /* also NaN */
            m->pos[v][k] = (float)e->p[v % 3][k];
            m->lo[k] = fminf(m->lo[k], m->pos[v][k]);
            m->hi[k] = fmaxf(m->hi[k], m->pos[v][k]);
        }
    }
    return QR_OK;
}

/* ---- PLY ----------------------------------------------------------------------- */

static int write_ply(const Mesh *m, const qr_Solution *sol, double stops,
                     qrU_Out *o)
{
    fprintf(o->f, "ply\nformat binary_little_endian 1.0\n"
                  "comment qmcrad %s solution: %llu paths; red green blue: sRGB of "
                  "the radiance times 2^%.4f, clamped; radiance_*: linear, W/(sr m^2) "
                  "in the scene's units\n"
                  "element vertex %zu\nproperty float x\nproperty float y\n"
                  "property float z\nproperty uchar red\nproperty uchar green\n"
                  "property uchar blue\nproperty float radiance_r\n"
                  "property float radiance_g\nproperty float radiance_b\n"
                  "element face %zu\nproperty list uchar int vertex_indices\n"
                  "end_header\n", QR_VERSION, (unsigned long long)sol->paths, stops,
            m->nvert, sol->nelements);
    unsigned char rec[27];
    for (size_t v = 0; v < m->nvert; v++) {
        for (int k = 0; k < 3; k++) {
            put_f32(rec + 4 * k, m->pos[v][k]);
            rec[12 + k] = qrP_srgb8(m->col[v][k]);
            put_f32(rec + 15 + 4 * k, m->rad[v][k]);
        }
        if (fwrite(rec, 1, 27, o->f) != 27) return QR_EIO;
    }
    for (size_t e = 0; e < sol->nelements; e++) {
        rec[0] = 3;
        for (int k = 0; k < 3; k++) put_u32(rec + 1 + 4 * k, (uint32_t)(3 * e + (size_t)k));
        if (fwrite(rec, 1, 13, o->f) != 13) return QR_EIO;
    }
    return QR_OK;
}

/* ---- glTF ---------------------------------------------------------------------- */

/* The binary buffer: positions, colours, radiance, one after another. */
static unsigned char *gltf_buffer(const Mesh *m, size_t *len)
{
    size_t n = m->nvert * 12;
    unsigned char *b = QR_MALLOC(3 * n + 1);
    if (!b) return NULL;
    for (size_t v = 0; v < m->nvert; v++)
        for (int k = 0; k < 3; k++) {
            put_f32(b + 12 * v + 4 * (size_t)k, m->pos[v][k]);
            put_f32(b + n + 12 * v + 4 * (size_t)k, m->col[v][k]);
            put_f32(b + 2 * n + 12 * v + 4 * (size_t)k, m->rad[v][k]);
        }
    *len = 3 * n;
    return b;
}

static const char b64[] =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

static int write_base64(FILE *f, const unsigned char *p, size_t n)
{
    for (size_t i = 0; i < n; i += 3) {
        uint32_t v = (uint32_t)p[i] << 16 | (i + 1 < n ? (uint32_t)p[i + 1] << 8 : 0) |
                     (i + 2 < n ? p[i + 2] : 0);
        char q[4] = {b64[v >> 18], b64[(v >> 12) & 63],
                     i + 1 < n ? b64[(v >> 6) & 63] : '=', i + 2 < n ? b64[v & 63] : '='};
        if (fwrite(q, 1, 4, f) != 4) return -1;
    }
    return 0;
}

/* fmt printed into a new QR_MALLOC'd string, or NULL. */
static char *printed(const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 1, 2)))
#endif
    ;
static char *printed(const char *fmt, ...)
{
    va_list ap, again;
    va_start(ap, fmt);
    va_copy(again, ap);
    int k = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    char *out = k >= 0 ? QR_MALLOC((size_t)k + 1) : NULL;
    if (out) vsnprintf(out, (size_t)k + 1, fmt, again);
    va_end(again);
    return out;
}

/* The JSON of the file (QR_MALLOC'd), or NULL: for a GLB all of it, for a
   .gltf all up to the buffer's data URI, which the caller writes and then
   closes with "\"}]}". Numbers in the "C" locale (the callers hold it). */
static char *gltf_json(const Mesh *m, size_t len, const qr_Solution *sol,
                       double stops, int glb)
{
    size_t n = m->nvert * 12;
    return printed(
            "{\"asset\":{\"version\":\"2.0\",\"generator\":\"qmcrad %s\","
            "\"extras\":{\"paths\":%llu,\"exposure_stops\":%.6g,"
            "\"note\":\"COLOR_0: the radiance times 2^exposure_stops, clamped "
            "to [0,1]; _RADIANCE: the radiance\"}},"
            "\"extensionsUsed\":[\"KHR_materials_unlit\"],"
            "\"scene\":0,\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
            "\"materials\":[{\"pbrMetallicRoughness\":{\"baseColorFactor\":[1,1,1,1],"
            "\"metallicFactor\":0,\"roughnessFactor\":1},\"doubleSided\":true,"
            "\"extensions\":{\"KHR_materials_unlit\":{}}}],"
            "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0,"
            "\"COLOR_0\":1,\"_RADIANCE\":2},\"material\":0,\"mode\":4}]}],"
            "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":%zu,"
            "\"type\":\"VEC3\",\"min\":[%.9g,%.9g,%.9g],\"max\":[%.9g,%.9g,%.9g]},"
            "{\"bufferView\":1,\"componentType\":5126,\"count\":%zu,\"type\":\"VEC3\"},"
            "{\"bufferView\":2,\"componentType\":5126,\"count\":%zu,\"type\":\"VEC3\"}],"
            "\"bufferViews\":[{\"buffer\":0,\"byteOffset\":0,\"byteLength\":%zu,"
            "\"target\":34962},{\"buffer\":0,\"byteOffset\":%zu,\"byteLength\":%zu,"
            "\"target\":34962},{\"buffer\":0,\"byteOffset\":%zu,\"byteLength\":%zu,"
            "\"target\":34962}],\"buffers\":[{\"byteLength\":%zu%s",
            QR_VERSION, (unsigned long long)sol->paths, stops, m->nvert,
            (double)m->lo[0], (double)m->lo[1], (double)m->lo[2], (double)m->hi[0],
            (double)m->hi[1], (double)m->hi[2], m->nvert, m->nvert, n, n, n, 2 * n, n,
            len, glb ? "}]}" : ",\"uri\":\"data:application/octet-stream;base64,");
}

/* The file's bytes after the header: .gltf JSON with the buffer in base64;
   .glb the JSON chunk padded with spaces and the BIN chunk with zeros, to
   4 bytes (glTF 2.0, "Binary glTF Layout"). */
static int write_gltf(FILE *f, const char *json, const unsigned char *bin,
                      size_t len, int glb)
{
    size_t jlen = strlen(json);
    if (!glb)
        return fputs(json, f) < 0 || write_base64(f, bin, len) || fputs("\"}]}\n", f) < 0
             ? QR_EIO : QR_OK;
    size_t jpad = (4 - jlen % 4) % 4, bpad = (4 - len % 4) % 4;
    unsigned char head[20], bh[8];
    put_u32(head, 0x46546C67);  /* "glTF" */
    put_u32(head + 4, 2);
    put_u32(head + 8, (uint32_t)(12 + 8 + jlen + jpad + 8 + len + bpad));
    put_u32(head + 12, (uint32_t)(jlen + jpad));
    put_u32(head + 16, 0x4E4F534A);  /* "JSON" */
    put_u32(bh, (uint32_t)(len + bpad));
    put_u32(bh + 4, 0x004E4942);  /* "BIN\0" */
    static const char spaces[4] = "   ", zeros[4] = {0};
    return fwrite(head, 1, 20, f) != 20 || fwrite(json, 1, jlen, f) != jlen ||
           fwrite(spaces, 1, jpad, f) != jpad || fwrite(bh, 1, 8, f) != 8 ||
           fwrite(bin, 1, len, f) != len || fwrite(zeros, 1, bpad, f) != bpad
         ? QR_EIO : QR_OK;
}

/* ---- Public ---------------------------------------------------------------------- */

double qr_solution_exposure(const qr_Solution *sol)
{
    double sum = 0, area = 0;
    for (size_t e = 0; e < sol->nelements; e++) {
        const qr_Element *el = &sol->elements[e];
        double y = 0.2126 * el->L[0] + 0.7152 * el->L[1] + 0.0722 * el->L[2];
        if (y > 0 && el->area > 0) {
            sum += el->area * log(y);
            area += el->area;
        }
    }
    return area > 0 ? log2(0.18 / exp(sum / area)) : 0;
}

int qr_mesh_format(const char *path)
{
    size_t n = strlen(path);
    if (n >= 4 && !strcmp(path + n - 4, ".ply")) return QR_MESH_PLY;
    if (n >= 5 && !strcmp(path + n - 5, ".gltf")) return QR_MESH_GLTF;
    if (n >= 4 && !strcmp(path + n - 4, ".glb")) return QR_MESH_GLB;
    return 0;
}

int qr_mesh_save(const qr_Solution *sol, const char *path,
                 const qr_RenderOptions *opt, double stops, qr_Error *err)
{
    int format = qr_mesh_format(path);
    if (!format)
        return qrU_error(err, QR_EINPUT, "%s: not a mesh file name (.ply, .gltf, "
                         ".glb)", path);
    if (sol->nelements > (size_t)(UINT32_MAX / 36) || !isfinite(stops))
        return qrU_error(err, QR_EINPUT, "%s: %zu elements are more than a glTF "
                         "buffer holds, or the exposure is not finite", path,
                         sol->nelements);
    /* Everything is made before the file is opened, so that nothing but a
       failed write can leave it half written (and then it is not kept). */
    Mesh m;
    unsigned char *bin = NULL;
    char *json = NULL;
    size_t len = 0;
    qrU_Locale loc;
    qrU_locale_begin(&loc);
    int rc = mesh_build(&m, sol, opt, stops);
    if (rc == QR_OK && format != QR_MESH_PLY &&
        (!(bin = gltf_buffer(&m, &len)) || !(json = gltf_json(&m, len, sol, stops,
                                                              format == QR_MESH_GLB))))
        rc = QR_ENOMEM;
    qrU_locale_end(&loc);
    if (rc != QR_OK) {
        QR_FREE(bin);
        QR_FREE(json);
        mesh_free(&m);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    }
    qrU_Out o;
    rc = qrU_out_open(&o, path, err);
    if (rc == QR_OK) {
        /* A failed write leaves the stream's error set: the close says so. */
        (void)(format == QR_MESH_PLY ? write_ply(&m, sol, stops, &o)
                                     : write_gltf(o.f, json, bin, len, format == QR_MESH_GLB));
        rc = qrU_out_close(&o, err);  /* a failed write shows here */
    }
    QR_FREE(bin);
    QR_FREE(json);
    mesh_free(&m);
    return rc;
}
