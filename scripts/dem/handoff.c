/* The floor of the ghost-state hand-over on this machine (docs/dem.md, Performance, tenth
 * session): two threads pinned to CPUs 0 and 1 each write BYTES into their mailbox of the
 * step's parity, meet at a spinning barrier, copy the other's mailbox into a local buffer, then
 * spin ~20 us (a step's other work) and meet again. Prints the mean write and read times per
 * step for each thread.
 *
 *   gcc -O2 -pthread scripts/dem/handoff.c -o /tmp/handoff && /tmp/handoff 17280 [nt]
 *
 * `nt` writes with non-temporal stores (movnti, then sfence before the barrier), as the
 * engine's pack does on x86_64 (crates/dem/src/engine/stream.rs). On the AMD EPYC (Zen 2)
 * vCPUs of the eleventh session: 6.0-6.9 us writing and 2.2-2.5 us reading with ordinary stores,
 * 1.0 and 2.9 us with `nt`.
 *
 * 17280 bytes = 240 ghosts x 72 bytes (position, velocity, angular velocity), what a slab of
 * the bench cell sends per step; 11520 = the same without positions.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <time.h>
#include <immintrin.h>
// Two threads; each step: write BYTES into my outbox[parity], barrier, read the other's outbox[parity] into a local buffer.
static int BYTES; static int NT; static int STEPS=20000;
static double *box[2][2]; static double *loc[2];
static _Atomic int cnt __attribute__((aligned(128))); static _Atomic int gen __attribute__((aligned(128)));
static double tw[2], tr[2];
static void pin(int c){cpu_set_t s;CPU_ZERO(&s);CPU_SET(c,&s);pthread_setaffinity_np(pthread_self(),sizeof s,&s);}
static void barrier(){int g=atomic_load(&gen); if(atomic_fetch_add(&cnt,1)==1){atomic_store(&cnt,0);atomic_fetch_add(&gen,1);} else while(atomic_load(&gen)==g) __builtin_ia32_pause();}
static double now(){struct timespec t;clock_gettime(CLOCK_MONOTONIC,&t);return t.tv_sec*1e9+t.tv_nsec;}
void* run(void*a){int me=(long)a; pin(me); int n=BYTES/8; double s=0;
 for(int st=0;st<STEPS;st++){int p=st&1; double t0=now(); double*o=box[me][p]; if(NT){long long*q=(long long*)o; for(int i=0;i<n;i++) _mm_stream_si64(q+i,(long long)(st+i)); _mm_sfence();} else for(int i=0;i<n;i++) o[i]=st+i; double t1=now(); barrier(); double t2=now(); double*in=box[1-me][p]; double*l=loc[me]; for(int i=0;i<n;i++) l[i]=in[i]; double t3=now(); s+=l[n/2]; tw[me]+=t1-t0; tr[me]+=t3-t2;
  // some local work to evict nothing: spin ~20us
  double t4=now(); while(now()-t4<20000) s+=1e-9; barrier(); }
 return (void*)(long)(s>0);}
int main(int c,char**v){BYTES=atoi(v[1]); NT=c>2&&!strcmp(v[2],"nt"); for(int i=0;i<2;i++){for(int p=0;p<2;p++) box[i][p]=aligned_alloc(64,BYTES); loc[i]=aligned_alloc(64,BYTES);} pthread_t t[2]; for(long i=0;i<2;i++) pthread_create(&t[i],0,run,(void*)i); for(int i=0;i<2;i++) pthread_join(t[i],0);
 printf("%d bytes%s: write %.2f us, read %.2f us per step (thread 0), %.2f/%.2f (thread 1)\n",BYTES,NT?" (nt)":"",tw[0]/STEPS/1e3,tr[0]/STEPS/1e3,tw[1]/STEPS/1e3,tr[1]/STEPS/1e3);}
