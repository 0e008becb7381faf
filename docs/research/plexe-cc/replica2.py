import json, math, sys
from scen import *
name=sys.argv[1]; fn=sys.argv[2]; ballistic = len(sys.argv)>3 and sys.argv[3]=="ballistic"
log=json.load(open(fn)); sc=SCEN[name]
DT=0.1; TAU=0.5; ALPHA=DT/(TAU+DT); OMA=1-ALPHA
ACCEL=2.5; DECEL=9.0; VLIM=40.0; VMAXT=50.0
C1,XI,WN=0.5,1.0,0.2
a1=1-C1; a2=C1; a3=-(2*XI-C1*(XI+math.sqrt(XI*XI-1)))*WN; a4=-(XI+math.sqrt(XI*XI-1))*WN*C1; a5=-WN*WN
PH,PKP,PKD=0.5,0.2,0.7
FKA,FKV,FKP,FH,FD=2.4,0.6,12.0,4.0,5.0
KP,LAM,HW,CCA,CCD=1.0,0.1,1.5,1.5,1.5
ids=["v0","v1","v2","v3"]
class Par: pass
par={v:dict(ccds=14.0,fa=(0,0.0),umin=-1e6,umax=1e6) for v in ids}
for v,d in sc["ccds"].items():
    if d is not None: par[v]["ccds"]=float(d)
def apply_events(tt):
    for (te,v,key,val) in sc["events"]:
        if abs(tt-te)<1e-9:
            if key=="ccds": par[v]["ccds"]=float(val)
            if key=="ccfa": f,a=val.split(":"); par[v]["fa"]=(int(f),float(a))
            if key=="ccumax": par[v]["umax"]=float(val)
            if key=="ccumin": par[v]["umin"]=float(val)
binds={"maxNext":0,"laneMax":0,"engineClip":0,"vzero":0,"uclip":0}
def step(S,uprev,laneMaxV):
    out={}; unew={}
    for i,vid in enumerate(ids):
        x,v,a=S[vid]; p=par[vid]
        gap=float('inf') if i==0 else S[ids[i-1]][0]-L-x-MG
        if p["fa"][0]: uc=p["fa"][1]
        elif vid=="v0":
            uc=min(CCA,max(-CCD,-KP*(v-p["ccds"])))
        elif vid=="v1":
            vp=S["v0"][1]; vl=S["v0"][1]
            uc=a1*uprev["v0"]+a2*uprev["v0"]+a3*(v-vp)+a4*(v-vl)+a5*(-gap+5.0)
        elif vid=="v2":
            vp=S["v1"][1]
            uc=uprev["v2"]+(1/PH*(-uprev["v2"]+PKP*(gap-(2+PH*v))+PKD*(vp-v-PH*a)+uprev["v1"]))*DT
        elif vid=="v3":
            vp=S["v2"][1]; vl=S["v0"][1]
            uc=-FKA*a+FKV*(vp-v)+FKP*(gap-FD-FH*(v-vl))
        vv=max(0.0, v+uc*DT)
        lm=max(laneMaxV[vid], max(v-DECEL*DT,0.0))
        mn=v+ACCEL*DT
        vPos=min(mn,lm,vv)
        if vPos<vv: binds["maxNext" if mn<=lm else "laneMax"]+=1
        u=(vPos-v)/DT
        uc2=min(p["umax"],max(p["umin"],u))
        if uc2!=u: binds["uclip"]+=1
        u=uc2
        raw=ALPHA*u+OMA*a
        ae=min(ACCEL,max(-DECEL,raw))
        if ae!=raw: binds["engineClip"]+=1
        vn=max(0.0,v+ae*DT)
        if vn==0.0 and v+ae*DT<0: binds["vzero"]+=1
        an=(vn-v)/DT
        if ballistic: xn=x+(v+vn)/2*DT   # placeholder, checked below
        else: xn=x+vn*DT
        out[vid]=(xn,vn,an); unew[vid]=u
    return out,unew
def lmv(sf): return {v:min(VMAXT, VLIM*sf[v]) for v in ids}
# free run
S={v:(log[0][v]["x"],log[0][v]["v"],log[0][v]["a"]) for v in ids}
uprev={v:0.0 for v in ids}
sf={v:log[0][v]["sf"] for v in ids}
err={v:0.0 for v in ids}; first=None
for k in range(len(log)-1):
    tt=log[k]["t"]; apply_events(tt)
    S,uprev=step(S,uprev,lmv(sf))
    sf={v:par[v]["ccds"]/VLIM for v in ids}   # finalizeSpeed: setChosenSpeedFactor(ccDesiredSpeed / speedLimit)
    for v in ids:
        e=max(abs(S[v][0]-log[k+1][v]["x"]),abs(S[v][1]-log[k+1][v]["v"]),abs(S[v][2]-log[k+1][v]["a"]))
        err[v]=max(err[v],e)
        if e>1e-9 and first is None: first=(k,tt,v,S[v],log[k+1][v])
print(name,"free-run max abs err:",{v:"%.2e"%err[v] for v in ids}); print("binds",binds); print("first",first)
