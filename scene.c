/* scene.c - what a valid scene is, and scenes built from arrays: the
   triangles, reflectances rho_k and emitted radiances Le_k of ALGORITHM.md
   section 2.

   The rules (docs/FORMATS.md, "Scenes"): at most QR_MAX_VERTICES vertices and
   QR_MAX_TRIANGLES triangles, every coordinate finite and within
   QR_MAX_COORD, every vertex and material index in range, every
   reflectance Kd in [0,1] and every emitted radiance Ke finite and >= 0.
   The loader (obj.c) applies them line by line and names the line;
   qr_scene_new applies them to the arrays it is given, and qr_solve to
   every scene it gets, so that a hand-filled qr_Scene is held to the same
   rules with the same words ("Kd 1.5 is outside [0,1] (a reflectance)").
   Zero-area triangles are valid: they are kept and never hit. */
#include <math.h>
#include <string.h>

#include "qr_internal.h"

int qrS_check_coord(double x, char *msg, size_t cap)
{
    if (!isfinite(x))
        snprintf(msg, cap, "coordinate %g is not finite", x);
    else if (fabs(x) > QR_MAX_COORD)
        snprintf(msg, cap, "coordinate %g is too large (limit %g)", x,
                 QR_MAX_COORD);
    else
        return 0;
    return -1;
}

/* A reflectance, Kd or Ks (what names it in the message), in [0,1]. */
static int check_reflectance(const double r[3], const char *what, char *msg,
                             size_t cap)
{
    for (int k = 0; k < 3; k++)
        if (!(r[k] >= 0 && r[k] <= 1)) {  /* NaN too */
            snprintf(msg, cap, "%s %g is outside [0,1] (a reflectance)", what, r[k]);
            return -1;
        }
    return 0;
}

int qrS_check_kd(const double kd[3], char *msg, size_t cap)
{
    return check_reflectance(kd, "Kd", msg, cap);
}

int qrS_check_ks(const double ks[3], char *msg, size_t cap)
{
    return check_reflectance(ks, "Ks", msg, cap);
}

int qrS_check_ke(const double ke[3], char *msg, size_t cap)
{
    for (int k = 0; k < 3; k++)
        if (!(ke[k] >= 0 && isfinite(ke[k]))) {
            snprintf(msg, cap, ke[k] < 0 ? "Ke %g is negative (an emitted "
                                           "radiance)" : "Ke %g is not finite",
                     ke[k]);
            return -1;
        }
    return 0;
}

void qrS_material_init(qr_Material *m, const char *name)
{
    memset(m, 0, sizeof *m);
    snprintf(m->name, sizeof m->name, "%s", name);
    m->kd[0] = m->kd[1] = m->kd[2] = 0.5;  /* README: the default material */
    m->d = 1;
    m->illum = -1;
    for (int k = 0; k < 3; k++) m->kd_map.s[k] = m->ke_map.s[k] = 1;
}

/* The scene's name for messages: its own, or "(scene)" if it has none or
   it is not a string. */
static const char *name_of(const qr_Scene *s)
{
    return s->name[0] && memchr(s->name, 0, sizeof s->name) ? s->name
                                                            : "(scene)";
}

int qrS_specular(const qr_Material *m, double *lobe_max, double *scale)
{
    double ks = fmax(m->ks[0], fmax(m->ks[1], m->ks[2])),
           kd = fmax(m->kd[0], fmax(m->kd[1], m->kd[2]));
    int kind = !(ks > 0) || m->illum == 0 || m->illum == 1 ? QRS_DIFFUSE
             : m->illum == 3 || m->illum == 5 ? QRS_MIRROR : QRS_GLOSSY;
    double n = m->ns > 0 ? m->ns : 0;
    *lobe_max = kind == QRS_GLOSSY ? (n + 2) / (n + 1) : 1;
    double total = kind ? *lobe_max * ks + kd : kd;
    *scale = total > 1 ? 1 / total : 1;
    return kind;
}

int qrS_check_texture(const qr_Texture *t, int emitter, char *msg, size_t cap)
{
    double lo[3], hi[3];
    qrT_range(t, lo, hi);
    for (int c = 0; c < 3; c++) {
        if (!(lo[c] >= 0) || !isfinite(hi[c]) || (!emitter && hi[c] > 1)) {
            snprintf(msg, cap, "texel values from %g to %g: a %s texture's "
                     "must be %s", lo[c], hi[c], emitter ? "map_Ke" : "map_Kd",
                     emitter ? "finite and >= 0" : "in [0,1] (a reflectance)");
            return -1;
        }
    }
    return 0;
}

/* A map's texture index in range, its -o and -s finite; and (once per
   texture, by checked[]) its texels within the rule of its use. */
static int check_map(const qr_Scene *s, const qr_TexMap *m, int emitter,
                     unsigned char *checked, char *msg, size_t cap)
{
    if (m->texture == 0) return 0;
    if (m->texture < 0 || (size_t)m->texture > s->ntextures) {
        snprintf(msg, cap, "texture %d out of range (%zu textures)",
                 (int)m->texture - 1, s->ntextures);
        return -1;
    }
    for (int k = 0; k < 3; k++)
        if (!isfinite(m->o[k]) || !isfinite(m->s[k]) || fabs(m->o[k]) > 1e9 ||
            fabs(m->s[k]) > 1e9) {
            snprintf(msg, cap, "a texture map's -o or -s is not finite (or "
                     "beyond 1e9)");
            return -1;
        }
    const qr_Texture *t = &s->textures[m->texture - 1];
    int bit = emitter ? 2 : 1;
    if (checked[m->texture - 1] & bit) return 0;
    checked[m->texture - 1] |= (unsigned char)bit;
    if (t->levels < 1 || t->levels > QR_TEX_LEVELS || t->width < 1 ||
        t->height < 1 || t->lw[0] != t->width || t->lh[0] != t->height ||
        !t->level[0]) {
        snprintf(msg, cap, "texture %d is not a decoded image", (int)m->texture - 1);
        return -1;
    }
    return qrS_check_texture(t, emitter, msg, cap);
}

/* Texture coordinates finite and indexed in range. */
static int check_texcoords(const qr_Scene *s, qr_Error *err)
{
    const char *name = name_of(s);
    if ((s->ntexcoords && !s->texcoords) || (s->ntextures && !s->textures))
        return qrU_error(err, QR_EINPUT, "%s: an array is NULL but its count "
                         "is not 0", name);
    for (size_t i = 0; i < s->ntexcoords; i++)
        for (int k = 0; k < 2; k++)
            if (!isfinite(s->texcoords[i][k]) || fabs(s->texcoords[i][k]) > 1e9)
                return qrU_error(err, QR_EINPUT, "%s: texture coordinate %zu "
                                 "is not finite (or beyond 1e9)", name, i);
    for (size_t i = 0; s->tri_uv && i < s->ntriangles; i++)
        for (int k = 0; k < 3; k++)
            if (s->tri_uv[i][k] < -1 || s->tri_uv[i][k] >= (int64_t)s->ntexcoords)
                return qrU_error(err, QR_EINPUT, "%s: triangle %zu: texture "
                                 "coordinate index %d out of range (%zu)", name,
                                 i, (int)s->tri_uv[i][k], s->ntexcoords);
    return QR_OK;
}

static int check_materials(const qr_Scene *s, qr_Error *err)
{
    char msg[200];
    unsigned char *checked = qrU_calloc(s->ntextures + 1, 1);
    if (!checked) return qrU_error(err, QR_ENOMEM, "%s: out of memory", name_of(s));
    int rc = QR_OK;
    for (size_t m = 0; m < s->nmaterials && rc == QR_OK; m++) {
        const qr_Material *mt = &s->materials[m];
        if (qrS_check_kd(mt->kd, msg, sizeof msg) == 0 &&
            qrS_check_ks(mt->ks, msg, sizeof msg) == 0 &&
            qrS_check_ke(mt->ke, msg, sizeof msg) == 0 &&
            check_map(s, &mt->kd_map, 0, checked, msg, sizeof msg) == 0 &&
            check_map(s, &mt->ke_map, 1, checked, msg, sizeof msg) == 0)
            continue;
        rc = qrU_error(err, QR_EINPUT, "%s: material %zu '%.100s': %s",
                       name_of(s), m,
                       memchr(mt->name, 0, sizeof mt->name) ? mt->name : "?",
                       msg);
    }
    QR_FREE(checked);
    return rc;
}

int qrS_validate(const qr_Scene *s, qr_Error *err)
{
    char msg[200];
    if (!s) return qrU_error(err, QR_EINPUT, "no scene (NULL)");
    const char *name = name_of(s);
    if (s->nvertices > QR_MAX_VERTICES || s->ntriangles > QR_MAX_TRIANGLES)
        return qrU_error(err, QR_EINPUT, "%s: %zu vertices and %zu triangles "
                         "(limits %d and %d)", name, s->nvertices,
                         s->ntriangles, QR_MAX_VERTICES, QR_MAX_TRIANGLES);
    if ((s->nvertices && !s->vertices) || (s->ntriangles && !s->triangles) ||
        (s->nmaterials && !s->materials))
        return qrU_error(err, QR_EINPUT, "%s: an array is NULL but its count "
                         "is not 0", name);
    for (size_t i = 0; i < s->nvertices; i++)
        for (int k = 0; k < 3; k++)
            if (qrS_check_coord(s->vertices[i][k], msg, sizeof msg))
                return qrU_error(err, QR_EINPUT, "%s: vertex %zu: %s", name, i,
                                 msg);
    for (size_t i = 0; i < s->ntriangles; i++) {
        const qr_Triangle *t = &s->triangles[i];
        for (int k = 0; k < 3; k++)
            if (t->v[k] < 0 || (size_t)t->v[k] >= s->nvertices)
                return qrU_error(err, QR_EINPUT, "%s: triangle %zu: vertex "
                                 "index %d out of range (%zu vertices)", name,
                                 i, (int)t->v[k], s->nvertices);
        if (t->material < 0 || (size_t)t->material >= s->nmaterials)
            return qrU_error(err, QR_EINPUT, "%s: triangle %zu: material index "
                             "%d out of range (%zu materials)", name, i,
                             (int)t->material, s->nmaterials);
    }
    int rc = check_texcoords(s, err);
    return rc == QR_OK ? check_materials(s, err) : rc;
}

/* ---- Coincident triangles ----------------------------------------------- */

/* Triangle t's corners in a fixed order (lexicographic by x, y, z), -0
   made +0, so that a triangle and its twin give the same nine numbers. */
static void sorted_corners(const qr_Scene *s, size_t t, double c[9])
{
    const double *p[3];
    for (int k = 0; k < 3; k++) p[k] = s->vertices[s->triangles[t].v[k]];
    for (int i = 1; i < 3; i++)
        for (int j = i; j > 0; j--) {
            const double *a = p[j - 1], *b = p[j];
            int less = b[0] < a[0] || (b[0] == a[0] && (b[1] < a[1] ||
                       (b[1] == a[1] && b[2] < a[2])));
            if (!less) break;
            p[j - 1] = b;
            p[j] = a;
        }
    for (int k = 0; k < 9; k++) c[k] = p[k / 3][k % 3] + 0.0;
}

/* A hash of triangle t's sorted corners with its top bit set, or 0 if t
   has zero area; for triangles a .. b-1 into hash[a .. b-1], on one of
   qrS_survey's threads. A word at a time: a multiply and a shift per
   double. */
typedef struct Hashes {
    const qr_Scene *s;
    uint64_t *hash;
} Hashes;

static void corner_hashes(void *ud, size_t a, size_t b)
{
    const Hashes *x = ud;
    for (size_t t = a; t < b; t++) {
        double c[9], nrm[3];
        const int32_t *v = x->s->triangles[t].v;
        x->hash[t] = 0;
        if (qrU_unit_normal(x->s->vertices[v[0]], x->s->vertices[v[1]],
                            x->s->vertices[v[2]], nrm) == 0)
            continue;  /* never hit, never left */
        sorted_corners(x->s, t, c);
        uint64_t h = 0;
        for (int k = 0; k < 9; k++) {
            uint64_t w;
            memcpy(&w, &c[k], sizeof w);
            h = (h ^ w) * 0x9e3779b97f4a7c15ull;
            h ^= h >> 32;
        }
        x->hash[t] = h | 1ull << 63;
    }
}

long qrS_survey(const qr_Scene *s, size_t *ndegenerate, int32_t ex[2])
{
    /* The hashes on all threads; then, in triangle order, a table of the
       first triangle of each position (open addressing, the hash kept
       beside it so that corners are compared only where hashes agree). */
    size_t cap = 64;
    while (cap < 2 * s->ntriangles) cap *= 2;
    uint64_t *hash = QR_MALLOC((s->ntriangles + 1) * sizeof *hash);
    uint64_t *held = qrU_calloc(cap, sizeof *held);  /* the slot's hash, 0: free */
    int32_t *slot = QR_MALLOC(cap * sizeof *slot);
    long count = -1;
    if (!hash || !held || !slot) goto done;
    Hashes x = {s, hash};
    qrU_parallel(qrU_cpus(), s->ntriangles, corner_hashes, &x);
    count = 0;
    *ndegenerate = 0;
    ex[0] = ex[1] = -1;
    for (size_t t = 0; t < s->ntriangles; t++) {
        uint64_t h = hash[t];
        if (!h) {
            ++*ndegenerate;
            continue;
        }
        double c[9], d[9];
        size_t k = (size_t)h & (cap - 1);
        int twin = 0;
        for (; held[k]; k = (k + 1) & (cap - 1))
            if (held[k] == h) {
                sorted_corners(s, t, c);
                sorted_corners(s, (size_t)slot[k], d);
                if ((twin = !memcmp(c, d, sizeof c))) break;
            }
        if (!twin) {
            held[k] = h;
            slot[k] = (int32_t)t;
            continue;
        }
        count++;
        if (ex[0] < 0) {
            ex[0] = slot[k];
            ex[1] = (int32_t)t;
        }
    }
done:
    QR_FREE(hash);
    QR_FREE(held);
    QR_FREE(slot);
    return count;
}

int qr_scene_new(qr_Scene **out, const char *name, const double (*vertices)[3],
                 size_t nvertices, const qr_Triangle *triangles,
                 size_t ntriangles, const qr_Material *materials,
                 size_t nmaterials, qr_Error *err)
{
    /* The arrays seen as a scene, to be checked before anything is copied
       (the casts drop const: qrS_validate only reads). */
    qr_Scene view = {.nvertices = nvertices,
                     .vertices = (double(*)[3])vertices,
                     .ntriangles = ntriangles,
                     .triangles = (qr_Triangle *)triangles,
                     .nmaterials = nmaterials,
                     .materials = (qr_Material *)materials};
    *out = NULL;
    snprintf(view.name, sizeof view.name, "%s", name ? name : "(scene)");
    int rc = qrS_validate(&view, err);
    if (rc != QR_OK) return rc;
    qr_Scene *s = qrU_calloc(1, sizeof *s);
    if (!s) return qrU_error(err, QR_ENOMEM, "%s: out of memory", view.name);
    memcpy(s->name, view.name, sizeof s->name);
    s->vertices = QR_MALLOC(nvertices * sizeof *s->vertices + 1);
    s->triangles = QR_MALLOC(ntriangles * sizeof *s->triangles + 1);
    s->materials = QR_MALLOC(nmaterials * sizeof *s->materials + 1);
    if (!s->vertices || !s->triangles || !s->materials) {
        qr_scene_free(s);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", view.name);
    }
    if (nvertices) memcpy(s->vertices, vertices, nvertices * sizeof *s->vertices);
    if (ntriangles)
        memcpy(s->triangles, triangles, ntriangles * sizeof *s->triangles);
    for (size_t m = 0; m < nmaterials; m++) {
        s->materials[m] = materials[m];
        s->materials[m].name[sizeof s->materials[m].name - 1] = 0;
        s->materials[m].map_kd[sizeof s->materials[m].map_kd - 1] = 0;
        s->materials[m].map_ke[sizeof s->materials[m].map_ke - 1] = 0;
    }
    s->nvertices = nvertices;
    s->ntriangles = ntriangles;
    s->nmaterials = nmaterials;
    int32_t ex[2];
    if (qrS_survey(s, &s->ndegenerate, ex) < 0) {
        qr_scene_free(s);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", view.name);
    }
    *out = s;
    return QR_OK;
}

void qr_scene_free(qr_Scene *scene)
{
    if (!scene) return;
    QR_FREE(scene->vertices);
    QR_FREE(scene->triangles);
    QR_FREE(scene->materials);
    QR_FREE(scene->warnings);
    QR_FREE(scene->texcoords);
    QR_FREE(scene->tri_uv);
    for (size_t k = 0; k < scene->ntextures; k++) qrT_free(&scene->textures[k]);
    QR_FREE(scene->textures);
    for (size_t k = 0; k < scene->nfiles; k++) QR_FREE(scene->files[k]);
    QR_FREE(scene->files);
    QR_FREE(scene);
}

void qrS_bounds(const qr_Scene *s, double lo[3], double hi[3])
{
    for (int k = 0; k < 3; k++) lo[k] = HUGE_VAL, hi[k] = -HUGE_VAL;
    for (size_t t = 0; t < s->ntriangles; t++)
        for (int v = 0; v < 3; v++)
            for (int k = 0; k < 3; k++) {
                lo[k] = fmin(lo[k], s->vertices[s->triangles[t].v[v]][k]);
                hi[k] = fmax(hi[k], s->vertices[s->triangles[t].v[v]][k]);
            }
}
