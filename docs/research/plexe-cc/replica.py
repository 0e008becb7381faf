import json, math, sys
log=json.load(open(sys.argv[1] if len(sys.argv)>1 else "platoon_log.json"))
DT=0.1; TAU=0.5; ALPHA=DT/(TAU+DT); OMA=1-ALPHA
ACCEL=2.5; DECEL=9.0; L=4.0; MG=1.5; VLIM=40.0; VMAXT=50.0
C1,XI,WN=0.5,1.0,0.2
a1=1-C1; a2=C1; a3=-(2*XI-C1*(XI+math.sqrt(XI*XI-1)))*WN; a4=-(XI+math.sqrt(XI*XI-1))*WN*C1; a5=-WN*WN
PH,PKP,PKD=0.5,0.2,0.7
FKA,FKV,FKP,FH,FD=2.4,0.6,12.0,4.0,5.0
KP,LAM,HW,CCA,CCD=1.0,0.1,1.5,1.5,1.5
ids=["v0","v1","v2","v3"]
def ccds_at(tt):  # leader desired speed in force during the step starting at time tt
    if tt < 10-1e-9: return 25.0
    if tt < 28-1e-9: return 15.0
    return 28.0
def fixed_at(tt):
    return 25-1e-9 < tt < 28-1e-9
def step(S, uprev, tt, sf):
    """S: dict id->(x,v,a) at time tt; uprev: id->u_{k-1}; sf: id->chosen speed factor*limit (laneMaxV)"""
    out={}; unew={}
    for i,vid in enumerate(ids):
        x,v,a=S[vid]
        if i==0:
            gap=float('inf')
        else:
            xp,vp,ap=S[ids[i-1]]; gap=xp-L-x-MG
        if vid=="v0":
            if fixed_at(tt): uc=-3.0
            else:
                cc=min(CCA,max(-CCD,-KP*(v-ccds_at(tt))))
                uc=cc  # no leader -> gap > 250
        elif vid=="v1":
            xl,vl,al=S["v0"]; _,vp,_=S["v0"]
            uc=a1*uprev["v0"]+a2*uprev["v0"]+a3*(v-vp)+a4*(v-vl)+a5*(-gap+5.0)
        elif vid=="v2":
            _,vp,_=S["v1"]
            uc=uprev["v2"]+(1/PH*(-uprev["v2"]+PKP*(gap-(2+PH*v))+PKD*(vp-v-PH*a)+uprev["v1"]))*DT
        elif vid=="v3":
            _,vp,_=S["v2"]; _,vl,_=S["v0"]
            uc=-FKA*a+FKV*(vp-v)+FKP*(gap-FD-FH*(v-vl))
        vv=max(0.0, v+uc*DT)                       # _v
        laneMax=max(sf[vid], max(v-DECEL*DT,0.0))  # laneMaxV = MAX2(laneMaxV, vMinComfortable)
        vPos=min(v+ACCEL*DT, laneMax, vv)          # maximumLaneSpeedCF(maxNextSpeed, laneMaxV), then min with CF speeds
        u=(vPos-v)/DT                              # SPEED2ACCEL(vPos - speed), clip [-1e6,1e6]
        ae=min(ACCEL,max(-DECEL, ALPHA*u+OMA*a))   # FirstOrderLagModel
        vn=max(0.0, v+ae*DT)
        an=(vn-v)/DT
        xn=x+vn*DT
        out[vid]=(xn,vn,an); unew[vid]=u
    return out,unew
# one-step check
uprev={v:0.0 for v in ids}
sf={"v0":42.4,"v1":42.4,"v2":42.4,"v3":42.4}   # first step: random speedFactor (1.06*40) before CC sets it
maxerr={v:[0,0,0] for v in ids}; worst=None
for k in range(len(log)-1):
    tt=log[k]["t"]
    S={v:(log[k][v]["x"],log[k][v]["v"],log[k][v]["a"]) for v in ids}
    out,unew=step(S,uprev,tt,sf)
    for v in ids:
        for j,key in enumerate("xva"):
            e=abs(out[v][j]-log[k+1][v][key])
            if e>maxerr[v][j]: maxerr[v][j]=e
            if e>1e-6 and worst is None: worst=(k,tt,v,key,out[v][j],log[k+1][v][key])
    uprev=unew
    sf={"v0":ccds_at(tt),"v1":40.0,"v2":40.0,"v3":40.0}
    sf={k2:min(VMAXT,val) for k2,val in sf.items()}
print("one-step max abs errors (x,v,a):")
for v in ids: print(v, ["%.3e"%e for e in maxerr[v]])
print("first >1e-6:", worst)
# free-run check
S={v:(log[0][v]["x"],log[0][v]["v"],log[0][v]["a"]) for v in ids}
uprev={v:0.0 for v in ids}; sf={v:42.4 for v in ids}; fe={v:0 for v in ids}
for k in range(len(log)-1):
    tt=log[k]["t"]; S,uprev=step(S,uprev,tt,sf)
    sf={"v0":ccds_at(tt),"v1":40.0,"v2":40.0,"v3":40.0}
    for v in ids: fe[v]=max(fe[v],abs(S[v][0]-log[k+1][v]["x"]),abs(S[v][1]-log[k+1][v]["v"]))
print("free-run max abs err (x or v):",{v:"%.3e"%fe[v] for v in ids})
