/*
 * Stand-in for Kinova's SDK shared library (USBCommandLayerUbuntu.so), for tests without
 * hardware. Same exported extern "C" functions and struct layouts as Kinova's headers
 * (KinovaTypes.h, Kinova.API.USBCommandLayerUbuntu.h; see docs ROBOTICS.md 4.4), so the
 * bridge's ctypes path is exercised for real.
 *
 * It behaves like the arm's DSP: ANGULAR_VELOCITY points (degrees/s) queue in a 2000-entry
 * FIFO and each is executed for one 10 ms loop; with the FIFO empty the arm stands still.
 * Time is the monotonic clock, integrated lazily on every call. Everything it receives is
 * appended to the file named by SPRINGLINE_KINOVA_STUB_LOG (one line per call):
 *   I <t>                      InitAPI
 *   P <t> <type> <v1..v7> <n>  SendAdvanceTrajectory (type, actuator values, FIFO length)
 *   E <t>                      EraseAllTrajectories
 *   C <t>                      CloseAPI
 * SPRINGLINE_KINOVA_STUB_INIT holds the initial joint angles in degrees, comma-separated.
 *
 * Build: gcc -shared -fPIC -O2 -o libkinova_stub.so kinova_stub.c -lpthread -lm
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define NO_ERROR_KINOVA 1
#define ERROR_API_NOT_INITIALIZED 2101
#define MAX_KINOVA_DEVICE 20
#define SERIAL_LENGTH 20
#define FIFO_SIZE 2000
#define DSP_PERIOD 0.01
#define ANGULAR_VELOCITY 8

typedef struct { float Actuator1, Actuator2, Actuator3, Actuator4, Actuator5, Actuator6, Actuator7; } AngularInfo;
typedef struct { float Finger1, Finger2, Finger3; } FingersPosition;
typedef struct { AngularInfo Actuators; FingersPosition Fingers; } AngularPosition;
typedef struct { float X, Y, Z, ThetaX, ThetaY, ThetaZ; } CartesianInfo;
typedef struct {
    int Type; float Delay; CartesianInfo CartesianPosition; AngularInfo Actuators;
    int HandMode; FingersPosition Fingers;
} UserPosition;
typedef struct {
    float speedParameter1, speedParameter2, speedParameter3;
    float forceParameter1, forceParameter2, forceParameter3;
    float accelerationParameter1, accelerationParameter2, accelerationParameter3;
} Limitation;
typedef struct { UserPosition Position; int LimitationsActive; int SynchroType; Limitation Limitations; } TrajectoryPoint;
typedef struct { unsigned int TrajectoryCount; float UsedPercentage; unsigned int MaxSize; } TrajectoryFIFO;
typedef struct {
    char SerialNumber[SERIAL_LENGTH]; char Model[SERIAL_LENGTH];
    int VersionMajor, VersionMinor, VersionRelease, DeviceType, DeviceID;
} KinovaDevice;

/* The layouts the bridge relies on (ROBOTICS.md 4.4): fail the build if they drift. */
_Static_assert(sizeof(AngularPosition) == 40, "AngularPosition");
_Static_assert(sizeof(UserPosition) == 76, "UserPosition");
_Static_assert(sizeof(TrajectoryPoint) == 120, "TrajectoryPoint");
_Static_assert(sizeof(KinovaDevice) == 60, "KinovaDevice");

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int initialized = 0;
static double angles[7] = {189.08, 148.97, 206.26, 275.02, 189.08, 200.54, 179.91};
static double velocity[7];
static float fifo[FIFO_SIZE][7];
static int head = 0, count = 0;
static double last_tick = 0.0;
static FILE *logf = NULL;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void values(const AngularInfo *a, float out[7]) {
    out[0] = a->Actuator1; out[1] = a->Actuator2; out[2] = a->Actuator3; out[3] = a->Actuator4;
    out[4] = a->Actuator5; out[5] = a->Actuator6; out[6] = a->Actuator7;
}

static void put(AngularInfo *a, const double in[7]) {
    a->Actuator1 = in[0]; a->Actuator2 = in[1]; a->Actuator3 = in[2]; a->Actuator4 = in[3];
    a->Actuator5 = in[4]; a->Actuator6 = in[5]; a->Actuator7 = in[6];
}

/* Run the DSP loop up to the present: one FIFO entry per 10 ms, still when empty. */
static void advance(void) {
    double t = now();
    while (t - last_tick >= DSP_PERIOD) {
        if (count > 0) {
            for (int j = 0; j < 7; j++) velocity[j] = fifo[head][j];
            head = (head + 1) % FIFO_SIZE;
            count--;
        } else {
            memset(velocity, 0, sizeof velocity);
        }
        for (int j = 0; j < 7; j++) angles[j] += velocity[j] * DSP_PERIOD;
        last_tick += DSP_PERIOD;
    }
}

int InitAPI(void) {
    pthread_mutex_lock(&lock);
    const char *path = getenv("SPRINGLINE_KINOVA_STUB_LOG");
    if (path && !logf) logf = fopen(path, "a");
    const char *init = getenv("SPRINGLINE_KINOVA_STUB_INIT");
    if (init) {
        char buf[512];
        strncpy(buf, init, sizeof buf - 1);
        buf[sizeof buf - 1] = 0;
        char *tok = strtok(buf, ",");
        for (int j = 0; j < 7 && tok; j++, tok = strtok(NULL, ",")) angles[j] = atof(tok);
    }
    initialized = 1;
    count = 0;
    last_tick = now();
    if (logf) { fprintf(logf, "I %.6f\n", last_tick); fflush(logf); }
    pthread_mutex_unlock(&lock);
    return NO_ERROR_KINOVA;
}

int CloseAPI(void) {
    pthread_mutex_lock(&lock);
    if (logf) { fprintf(logf, "C %.6f\n", now()); fclose(logf); logf = NULL; }
    initialized = 0;
    pthread_mutex_unlock(&lock);
    return NO_ERROR_KINOVA;
}

int GetDevices(KinovaDevice devices[MAX_KINOVA_DEVICE], int *result) {
    memset(devices, 0, sizeof(KinovaDevice) * MAX_KINOVA_DEVICE);
    strcpy(devices[0].SerialNumber, "STUB00000001");
    strcpy(devices[0].Model, "j2s7s300");
    devices[0].VersionMajor = 6;
    *result = initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
    return initialized ? 1 : 0;
}

int SetActiveDevice(KinovaDevice device) { (void)device; return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED; }
int StartControlAPI(void) { return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED; }
int StopControlAPI(void) { return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED; }
int SetAngularControl(void) { return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED; }

int SendAdvanceTrajectory(TrajectoryPoint point) {
    pthread_mutex_lock(&lock);
    if (!initialized) { pthread_mutex_unlock(&lock); return ERROR_API_NOT_INITIALIZED; }
    advance();
    float v[7];
    values(&point.Position.Actuators, v);
    if (point.Position.Type == ANGULAR_VELOCITY && count < FIFO_SIZE) {
        /* A fresh stream starts on the next DSP loop, not in the past. */
        if (count == 0 && now() - last_tick > DSP_PERIOD) last_tick = now();
        int tail = (head + count) % FIFO_SIZE;
        memcpy(fifo[tail], v, sizeof v);
        count++;
    }
    if (logf) {
        fprintf(logf, "P %.6f %d", now(), point.Position.Type);
        for (int j = 0; j < 7; j++) fprintf(logf, " %.6f", v[j]);
        fprintf(logf, " %d\n", count);
        fflush(logf);
    }
    pthread_mutex_unlock(&lock);
    return NO_ERROR_KINOVA;
}

int EraseAllTrajectories(void) {
    pthread_mutex_lock(&lock);
    advance();
    count = 0;
    memset(velocity, 0, sizeof velocity);
    if (logf) { fprintf(logf, "E %.6f\n", now()); fflush(logf); }
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}

int GetGlobalTrajectoryInfo(TrajectoryFIFO *info) {
    pthread_mutex_lock(&lock);
    advance();
    info->TrajectoryCount = count;
    info->UsedPercentage = 100.0f * count / FIFO_SIZE;
    info->MaxSize = FIFO_SIZE;
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}

int GetAngularPosition(AngularPosition *out) {
    pthread_mutex_lock(&lock);
    advance();
    memset(out, 0, sizeof *out);
    put(&out->Actuators, angles);
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}

/* Velocities in Kinova's convention: 0..180 positive, 181..360 negative. */
int GetAngularVelocity(AngularPosition *out) {
    pthread_mutex_lock(&lock);
    advance();
    double v[7];
    for (int j = 0; j < 7; j++) v[j] = velocity[j] < 0 ? velocity[j] + 360.0 : velocity[j];
    memset(out, 0, sizeof *out);
    put(&out->Actuators, v);
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}
